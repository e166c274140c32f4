"""uavtrack_base: the base station (EKF plus centralized heading controller)."""
