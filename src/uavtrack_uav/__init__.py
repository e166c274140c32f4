"""uavtrack_uav: one node per UAV (namespace /uavN)."""
