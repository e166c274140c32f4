"""uavtrack_core: the ROS-free numerical core (models, EKF, controllers, scenario, simulation, metrics)."""
