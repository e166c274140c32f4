"""Bringing up the uavtrack graph: where its installed files are (``paths``) and the launch
description the launch files and ``run_system`` share (``launch_graph``)."""
