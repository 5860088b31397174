# Closed-loop speed profile: what the simulator's studies run with unless told otherwise.
# Speed, at the price of slightly dearer plans at times:
# - 512 LiDAR columns instead of 1024 (the 0.2 m costmap cells still get several returns each);
# - a 50 ms planner budget (C-BIT* finds its first solution in a few ms), and a search that stops
#   2048 edges after its last improvement of 0.1 % (planner.stall_edges; on the closed-loop
#   searches of seed 0 the cost stays within 1 % of the whole budget's in 99 % of calls, and the
#   planning time per tick falls by a quarter);
# - a 30 m x 30 m costmap (the 12 m planning window and the 15 m look-ahead fit with margin);
# - 1 Hz recording rates: trial bags keep odometry, battery and commands at 1 s and no IMU,
#   so the simulator need not synthesise them at 50-200 Hz (use `pivot teach` for grounding data).
sim:
  lidar_columns: 512
  rates:
    imu_hz: 1
    odom_hz: 1
    cmd_hz: 1
    battery_hz: 1
planner:
  budget_ms: 50
  stall_edges: 2048
geometry:
  size_x: 30
  size_y: 30
