"""``python -m uavtrack_tools.ddsnet DOMAIN``: the documented command, kept at its path (code: ``net.ddsnet``)."""

import sys

from uavtrack_tools.net.ddsnet import main

if __name__ == "__main__":
    sys.exit(main())
