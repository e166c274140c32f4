"""``python -m uavtrack_tools.cli``: the ``uavtrack`` command."""

import sys

from uavtrack_msgs_py.parent import die_with_parent
from uavtrack_tools.cli import main

die_with_parent()        # started by a launcher (run_system's live process): it ends with it
sys.exit(main())
