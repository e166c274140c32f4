"""uavtrack_tools: the orchestrator, the recorder and the ros2-style command line."""
