# Closed-loop speed profile: what the simulator's studies run with unless told otherwise.
# Speed, at the price of slightly dearer plans at times:
# - 512 LiDAR columns instead of 1024 (the 0.2 m costmap cells still get several returns each),
#   and a 30 m range: the 30 m x 30 m costmap keeps nothing beyond 21 m, so no ray is marched
#   further (trial bags' scans end there too);
# - a 30 ms planner budget (C-BIT* finds its first solution in a few ms), and a search that stops
#   1024 edges after its last improvement of 0.1 % (planner.stall_edges). On seeds 0 and 3 this
#   took planning from 19.4 to 16.0 ms per tick and a PIVOT trial from 82 to 74 s, with the same
#   interventions and autonomy within 0.5 points (README, "Where the time goes");
# - a 30 m x 30 m costmap (the 12 m planning window and the 15 m look-ahead fit with margin);
# - 1 Hz recording rates: trial bags keep odometry, battery and commands at 1 s and no IMU,
#   so the simulator need not synthesise them at 50-200 Hz (use `pivot teach` for grounding data).
sim:
  lidar_columns: 512
  lidar:
    max_range: 30
  rates:
    imu_hz: 1
    odom_hz: 1
    cmd_hz: 1
    battery_hz: 1
planner:
  budget_ms: 30
  stall_edges: 1024
geometry:
  size_x: 30
  size_y: 30
