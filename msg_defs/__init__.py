"""msg_defs: the message contract and the pure functions between ROS messages and the core."""
