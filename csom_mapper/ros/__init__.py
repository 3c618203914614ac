"""The ROS layer: every module that imports rclpy (the mapper node, bag_record, bag_play,
parameter helpers, QoS profiles, service clients, the benchmarks' pose flood, and
rclpy_compat: the one use of rclpy beyond its public API) and the ROS environment of the
processes the project starts.

May import: every layer below (core, formats, bags, pipeline, msg_defs). Nothing is imported
here, so `import csom_mapper.ros.ros_env` does not load rclpy.
"""
