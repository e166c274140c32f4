"""``python -m uavtrack_tools.cli``: the ``uavtrack`` command."""

import sys

from uavtrack_tools.cli import main

sys.exit(main())
