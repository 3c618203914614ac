# mapper_node / csom replay parameters for a Webots e-puck (shared/data/realbags/
# webots_epuck_range: nav_msgs/Odometry on /odom, IR proximity sensors /ps0../ps7 as
# sensor_msgs/Range that report finite distances above max_range instead of +inf).
#   csom replay BAG --params config/epuck.yaml --out DIR
# The e-puck is 7 cm wide and drives ~0.8 m in that bag, so the map is scaled down from the
# defaults (config/mapper.yaml); free space is the mean of its four front sensors
# (ps0, ps1 right of the nose, ps6, ps7 left), as the paper uses the Khepera's four.
/**:
  ros__parameters:
    pose_source: 'odometry'
    free_space_from: 'ir'
    ir_topics: ['ps0', 'ps1', 'ps6', 'ps7']
    # not REP 117: a finite range above max_range means nothing in range (+inf)
    clamp_ranges: true
    waypoint_insertion_distance: 0.1
    link_radius: 0.25
    max_step: 0.1
    vicinity_radius: 0.3
