"""The code of ``uavtrack topic``, ``node``, ``param``, ``service``, ``lifecycle`` and ``interface`` verbs, as
ros2cli's: topic list, info, type and find and node list (``graph``), ``echo``, ``hz``, ``bw``, ``pub``, node
info (``node``), parameters (``param``), services (``service``), managed nodes (``lifecycle``), interface
definitions (``interface``).

Each verb is a function of a ``ros.session.RosSession`` (the interface verbs need none) and its options,
returning lines or an exit code; it uses ``ros`` only (the command line that calls it is ``cli``).
"""
