# mapper_node parameters (ros2 run csom_mapper mapper_node --ros-args --params-file config/mapper.yaml).
# The CSOM parameters are csom_mapper.core.params.CsomParams; each has a ROS descriptor with its range.
/**:
  ros__parameters:
    # a waypoint observation farther than this (m) from every waypoint creates a new waypoint (a number in (0, 100])
    waypoint_insertion_distance: 0.5
    # a victim observation farther than this (m) from every victim creates a new victim (a number in (0, 100])
    victim_insertion_distance: 1.0
    # Kohonen's alpha: the winner moves this fraction of the way to the observation (a number in (0, 1])
    learning_rate: 0.1
    # h of a node k hops from the winner is neighbour_factor ** k (a number in [0, 1])
    neighbour_factor: 0.5
    # graph hops (over trusted edges) of the Kohonen vicinity; 0 = winner only (an integer in [0, 10])
    vicinity_hops: 1
    # a neighbour farther than this (m) from the winner is not updated (a number in (0, 100])
    vicinity_radius: 1.5
    # victim observations below this confidence are counted and ignored (a number in [0, 1])
    victim_confidence_threshold: 0.3
    # a node won at least this many times (with fix_confidence) becomes fixed (an integer in [1, 1e+09])
    fix_hits: 20
    # a node with this average confidence or more (and fix_hits) becomes fixed (a number in [0, 1])
    fix_confidence: 0.6
    # consecutive waypoint winners closer than this (m) add evidence to their edge; must exceed waypoint_insertion_distance (a number in (0, 100])
    link_radius: 1.2
    # a victim seen from a waypoint closer than this (m) adds evidence to their edge (a number in (0, 100])
    victim_link_radius: 3.0
    # a move between consecutive waypoint observations longer than this (m) is a GPS jump: it links nothing (a number in (0, 100])
    max_step: 0.5
    # edges with less evidence are kept but not trusted by the vicinity and the graph queries (an integer in [1, 1e+06])
    min_edge_evidence: 1
    # 'robot': a victim is where the robot stood (the paper); 'projected': bearing and range applied (one of 'robot', 'projected')
    victim_position_mode: 'robot'
    # where the robot's position comes from: 'gps' (NavSatFix), 'odometry' or 'pose'
    pose_source: 'gps'
    # 'ir': one free-space observation per set of IR readings; 'pose': each pose
    free_space_from: 'ir'
    # free-space confidence when free_space_from is 'pose' (no IR)
    default_free_confidence: 1.0
    # the IR Range topics
    ir_topics: ['ir/front_0', 'ir/front_1', 'ir/front_2', 'ir/front_3']
    # take finite ranges outside [min, max] as +/-inf (sensors not following REP 117)
    clamp_ranges: false
    # [lat, lon, alt] of the entrance; [0.0] = the first valid fix
    datum: [0.0]
    # 'auto' (reliable when all publishers are), 'reliable' or 'best_effort'
    input_qos: 'auto'
    # csom/markers rate (Hz)
    marker_rate: 2.0
    # map JSON loaded at start and autosaved ('' = none)
    map_file: ''
    # seconds between autosaves (steady clock)
    autosave_period: 10.0
    # at most this many seconds of header time a message waits for slower topics, to be
    # applied in stamp order (0 = arrival order; see csom_mapper/pipeline/session.py)
    reorder_window: 5.0
    # seconds without input after which held messages are applied
    idle_flush: 0.5
    # publish the header of every n-th applied input on csom/processed (latency benchmarks; 0 = off)
    echo_every: 0
