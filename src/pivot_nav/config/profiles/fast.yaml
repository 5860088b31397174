# Closed-loop speed profile: what the simulator's studies run with unless told otherwise.
# Speed, at the price of slightly dearer plans at times:
# - 512 LiDAR columns instead of 1024 (the 0.2 m costmap cells still get several returns each),
#   and a 22 m range: the 30 m x 30 m costmap, centred on the sensor, keeps nothing beyond its
#   corners at 21.2 m, so no ray is marched further (the costmaps of 40 scans along the route are
#   identical to those of a 30 m range; trial bags' scans end there too);
# - a planner budget counted in work, not time (planner.budget_edges_per_ms): 20 ms x 170
#   edges, 3400 edges taken from the queue. Over the route, with two workers on the 2-core
#   machine the README's figures come from, the search takes 165-180 edges per ms, so this is
#   about a 20 ms search there; C-BIT* finds its first solution in about 7 ms (90 % within
#   12 ms), and the search stops 1024 edges after its last improvement of 0.1 %
#   (planner.stall_edges). Where a search ends then depends on the problem only: a run is the
#   same on any machine, under any load and with any number of workers (with a wall-clock
#   budget two runs of one world differed, and a loaded machine planned worse);
# - a 30 m x 30 m costmap (the 12 m planning window and the 15 m look-ahead fit with margin);
# - the simulated VLM answers PIVOT (semantic.assessor: sim): a study asks no endpoint unless
#   told to (--assessor openai, or --set semantic.assessor=openai);
# - 1 Hz recording rates: trial bags keep odometry, battery and commands at 1 s and no IMU,
#   so the simulator need not synthesise them at 50-200 Hz (use `pivot teach` for grounding data).
sim:
  lidar_columns: 512
  lidar:
    max_range: 22
  rates:
    imu_hz: 1
    odom_hz: 1
    cmd_hz: 1
    battery_hz: 1
planner:
  budget_ms: 20
  budget_edges_per_ms: 170
  stall_edges: 1024
geometry:
  size_x: 30
  size_y: 30
semantic:
  assessor: sim
