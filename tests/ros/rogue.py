"""The rogue participant as a script (``uavtrack_tools.net.rogue``; the tests start it by path)."""

import sys

from uavtrack_tools.net.rogue import main

if __name__ == "__main__":
    sys.exit(main())
