"""uavtrack_sim: the world node (target truth, illuminator, /clock)."""
