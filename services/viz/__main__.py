import sys

from services.viz.node import main

sys.exit(main())
