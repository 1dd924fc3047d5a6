import sys

from services.hw_gateway.node import main

sys.exit(main())
