import sys

from services.height.node import main

sys.exit(main())
