import sys

from services.tilt.node import main

sys.exit(main())
