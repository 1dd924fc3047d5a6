import sys

from hexapod.cli import main

sys.exit(main())
