# sim_node parameters (ros2 run csom_mapper sim_node --ros-args --params-file config/sim.yaml).
/**:
  ros__parameters:
    # world YAML path, or a name in config/worlds
    world_file: 'paper'
    # seed of all sensor noise and the controller
    seed: 0
    # 'path' (the world's scripted path, like the paper's remotely guided run), 'explore',
    # 'frontier' (to a live mapper's goals, its explore on: csom_mapper/ros/live_goals.py),
    # 'random', 'idle'
    controller: 'path'
    # 1 = real time, 0 = as fast as possible
    real_time_factor: 1.0
    # sensor rates (Hz, 0 = off); each must be a whole number of 10 ms steps
    gps_rate: 5.0
    imu_rate: 20.0
    ir_rate: 10.0
    camera_rate: 10.0
    # GPS noise: 'uniform' (the paper; gps_noise = half-width, m) or 'gaussian' (gps_noise = sigma, m)
    gps_model: 'uniform'
    gps_noise: 0.1
    # GPS errors beyond white noise (sim_bridge/gps_faults.py): 'none' (default) or
    # 'realistic' = a bias wandering with sigma 0.5 m per axis and a 30 s time constant (it is
    # added to the NavSatFix covariance), a 5 m multipath jump 0.02 times a second held 1 s,
    # and a 3 s NO_FIX dropout 0.01 times a second
    gps_faults: 'none'
    # Single fault knobs override the preset's value when set (m, s, per second):
    # gps_bias_sigma: 0.5
    # gps_bias_tau: 30.0
    # gps_outlier_rate: 0.02
    # gps_outlier_magnitude: 5.0
    # gps_outlier_duration: 1.0
    # gps_dropout_rate: 0.01
    # gps_dropout_duration: 3.0
    # IR range noise amplitude (m)
    ir_noise: 0.005
    # victim detector's range limit (m): a grey blob deeper than this along the camera's
    # optical axis is not reported (at most the far clip plane, 8 m, the default); the
    # camera's image size and field of view are published on camera/camera_info
    detection_range: 8.0
    # the message of victim/detections: 'pointcloud' (sensor_msgs/PointCloud2, the default)
    # or 'detection3d' (vision_msgs/Detection3DArray, filled from the cloud's float32
    # values: the same map; docs/interfaces.md)
    detections: 'pointcloud'
    # wheel odometry on odom (nav_msgs/Odometry, frame odom, child base_link), dead-reckoned
    # with wheel slip: std of each wheel's travel per 10 ms step, as a fraction of it
    odometry: true
    odom_rate: 20.0
    odom_slip: 0.02
    # wheel errors beyond white slip (sim_bridge/odom_faults.py): 'none' (default) or
    # 'realistic' = each wheel's radius off by 0.3 % (1 sigma, drawn per run), and a wheel
    # spinning on debris about every 30 s for about 0.5 s, its encoder reading 30 % extra,
    # and, while an obstacle holds the body, each wheel's encoder reading a fraction drawn
    # per contact in [0, 1] of the commanded travel the body did not make (stalled to spinning)
    odom_faults: 'none'
    # Single knobs override the preset's value when set (a fraction, per second, s, a fraction,
    # a fraction):
    # odom_radius_sigma: 0.003
    # odom_burst_rate: 0.0333
    # odom_burst_duration: 0.5
    # odom_burst_slip: 0.3
    # odom_contact_slip: 1.0
    # IMU errors (sim_bridge/imu_faults.py): 'none' (default: the true yaw plus white noise)
    # or 'realistic' = the yaw of an integrated consumer MEMS gyro: a turn-on bias of
    # 0.0005 rad/s (1 sigma) wandering 1e-5 rad/s per sqrt(s), an angle random walk of
    # 0.0003 rad/sqrt(s) and a 0.5 % scale factor error (1 sigma); its variance is added to
    # the orientation covariance
    imu_faults: 'none'
    # Single knobs override the preset's value when set (rad/s, rad/s/sqrt(s), rad/sqrt(s), a
    # fraction):
    # imu_gyro_bias_sigma: 0.0005
    # imu_gyro_bias_walk: 0.00001
    # imu_gyro_arw: 0.0003
    # imu_gyro_scale_sigma: 0.005
    # a 9-axis IMU's magnetometer heading on imu/heading (sensor_msgs/Imu, orientation only;
    # sim_bridge/magnetometer.py): 2 deg of white noise, and each wall and rubble box a lump
    # of steel whose field equals the Earth's at magnetometer_disturbance_range and falls with
    # the cube of the distance (up to 17 deg at 0.3 m, any angle within 0.2 m); off by default
    magnetometer: false
    magnetometer_rate: 10.0
    magnetometer_noise: 0.0349
    magnetometer_disturbance_range: 0.2
    # [lat, lon, alt] of the entrance (one datum for a whole team)
    datum: [46.5191, 6.5668, 400.0]
    # robots in the one world (sim_bridge/team.py): with more than 1, robot K's topics are
    # under robot_K/ and its frames prefixed robot_K/; the world's goals are split among them,
    # and robot K enters the entrance no earlier than (K - 1) * start_delay s
    robots: 1
    start_delay: 5.0
    # robots > 1: each tour ends with the way back to the entrance (what a robot found out of
    # the radio's range then reaches the base; sim_bridge/team.py)
    return_home: false
    # sim seconds to run (0 = no limit); shut down when the controller is done
    duration: 0.0
    exit_at_path_end: false
    # hold sim time until the GPS, IR and detection topics have a subscriber and every other
    # sensor topic a subscriber is seen on (odometry, IMU) has its match
    wait_for_subscribers: false
    # and until each of these nodes subscribes to every sensor topic (csom launch --record
    # sets it, so the bag starts with the first message); unset = none
    # wait_for_nodes: ['bag_record']
    # with wait_for_nodes: until those nodes subscribe to each of these topics as well (csom
    # launch --record sets the mapper's outputs); unset = none
    # wait_for_topics: ['/csom/map/graph', '/csom/markers']
    # publish /clock every this many 10 ms steps
    clock_every: 1
