# mapper_node / csom replay parameters for a GPS-only vehicle at 1 Hz (the real bags in
# shared/data/realbags/gps_nav_ws_*: NavSatFix on /gps, ~1 m between fixes, ~2 m noise).
#   csom replay BAG --params config/gps_route.yaml --out DIR
# The defaults (config/mapper.yaml) are for the paper's small robot with a 5 Hz, 0.1 m GPS:
# with them every 1 m step between fixes counts as a GPS jump (max_step 0.5 m) and nothing
# links. Scaled here to the fix spacing and the noise; no IR, so every fix is free space
# with confidence default_free_confidence (the vehicle drove there).
/**:
  ros__parameters:
    pose_source: 'gps'
    free_space_from: 'pose'
    default_free_confidence: 1.0
    # a waypoint every ~2 m of route (about the fix noise)
    waypoint_insertion_distance: 2.0
    # consecutive winners up to 4 m apart link; a step over 4 m between fixes is a jump
    link_radius: 4.0
    max_step: 4.0
    vicinity_radius: 4.0
    # a road vehicle about 2 m wide: an edge stands for the way it drove within its
    # half-width, on a grid of quarter metres (the defaults suit the 0.2 m sim robot)
    chord_tolerance: 1.0
    obstacle_cell: 0.25
