"""The benchmarks of `csom bench` and their targets: programs that time the code and print
their figures (not timed tests).

  core      the CSOM's observe() on maps of 1,000 to 100,000 nodes
  sim       the paper world with the camera at 10 Hz, times real time
  replay    `csom replay` of a simulated paper-world bag, times real time
  live      a real mapper_node flooded over loopback DDS at rising rates
  soak      one rate for minutes into mapper_node with bag_record recording
  targets   every figure's target and the MISSED mark of a figure that misses it

May import: anything, like cli (the ROS pieces of live and soak come from the ROS layer).
Nothing is imported here, so a benchmark's heavy imports (pybullet, rclpy) never slow another.
"""
