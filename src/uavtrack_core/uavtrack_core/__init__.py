"""uavtrack_core: the ROS-free numerical core, plain numpy and scipy (``lint-imports`` keeps ROS out).

Models: the target (``target``), the UAVs (``uav``, ``angles``), the bistatic delay/Doppler measurement
and its Jacobians (``bistatic``). Estimation: the EKF (``ekf``) and measurement gating (``gating``).
Control: the per-step problems (``objectives``), the projected-gradient and global searches
(``controllers``, ``projection``), the receding-horizon controller (``receding``), the interface a
controller implements (``controller_api``) and the registry that builds any of them by name
(``controller_registry``). Runs: the scenario (``scenario``, from a ROS 2 params file), the parties of a
run (``agents``), the offline simulation (``simulation``), stacked Monte-Carlo seeds (``montecarlo``),
random streams, metrics, plots, files and progress.

The bottom of the project: it imports nothing of uavtrack's other packages; the nodes and the offline
simulation both call it, so their numbers agree.
"""
