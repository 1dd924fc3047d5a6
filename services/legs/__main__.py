import sys

from services.legs.node import main

sys.exit(main())
