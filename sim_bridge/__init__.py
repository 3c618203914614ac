"""sim_bridge: the PyBullet debris world, the robot and its sensors (no rclpy here)."""
