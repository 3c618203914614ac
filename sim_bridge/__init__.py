"""sim_bridge: the PyBullet debris world, the robot and its sensors (no rclpy here).

Modules (imported on demand, so `import sim_bridge` stays cheap):
  world         WorldSpec/Box/Victim/Decoy, generate_world, save_world/load_world, validate_world
  decoys        person-grey debris: random_decoy, decoy_views (the tour's two views), checks
  ground_truth  GroundTruth: occupancy grid, clearance, segment test, shortest paths (eval only)
  physics       PhysicsWorld: one PyBullet DIRECT client, bodies, rays, TinyRenderer images
  robot         DiffDriveRobot, Pose2D, WheelCommand, RobotConfig
  sensors       IrArray/Gps/Imu/Camera and their readings (IrReading, GpsReading, ...)
  gps_faults    GpsFaults: wandering bias, outliers, NO_FIX dropouts; GPS_FAULT_PRESETS
  odometry      WheelOdometer, OdometryConfig, OdometryReading (odom frame, slip)
  controllers   PurePursuit (scripted path), ReactiveExplorer (IR only), RandomWheels, Idle
  sim           Simulation, SimConfig, SensorFrame, with_rates, with_gps_faults
  errors        SimError, WorldError, SimConfigError
"""

from typing import Final

#: What sim_node logs when its held time starts (every awaited subscriber is there): `csom
#: launch` counts --duration from this line (csom_mapper/cli/process_group.py, ready_line).
TIME_STARTS_LOG: Final = 'every sensor topic has its subscribers: starting'
