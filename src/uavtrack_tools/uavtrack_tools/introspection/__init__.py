"""The code of ``uavtrack topic``, ``node`` and ``param`` verbs, as ros2cli's: topic list and info and
node list (``graph``), ``echo``, ``hz``, ``bw``, ``pub``, node info (``node``), parameters (``param``).

Each verb is a function of a ``ros.session.RosSession`` and its options, returning lines or an exit
code; it uses ``ros`` only (the command line that calls it is ``cli``).
"""
