import sys

from services.guidance.node import main

sys.exit(main())
