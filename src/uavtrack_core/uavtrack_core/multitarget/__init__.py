"""Many targets: the scene (targets that appear and disappear), echoes with missed detections and clutter, data
association, track management, the team controller and the multi-target metrics; ROS-free."""
