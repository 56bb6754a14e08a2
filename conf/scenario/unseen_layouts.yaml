# Out of distribution (a, §V-A): a freshly generated layout per episode, with obstacle shapes and
# orientations unlike the training layouts, at the calibrated arena sizes; test crowd (7-10).
# Everything else as `test`, calibrated against Table II's NavMesh row
# (benchmarks/bench_calibration.py; README "Calibration"). Sources of each value:
scenario: unseen_layouts
layouts: [generated]
generated_size: [13.0, 19.0]  # the calibrated arenas span 13-19 m (authors' build)
num_robots: 3                # §V-A
num_pedestrians: [7, 10]     # §V-A (test)
pedestrian_radius: [0.3, 0.4]  # §V-A: body radius (ORCA among pedestrians, leg geometry)
pedestrian_collision: legs   # authors' build: a pedestrian collides as its two legs
pedestrian_speed: [0.8, 1.5] # §V-A (the authors' build: 0.8-1.2; measured: no difference)
goal_interval: [3.0, 5.0]    # §V-A: a new goal every 3-5 s
pedestrian_goal_range: 3.0   # ours: new goals within 3 m (authors: within 9 m, on arrival);
                             # measured: wider ranges sweep the arena and exceed CR NPC 0.41
robot_routes: crossing       # ours: goals across the arena's centre from the start, as in
robot_goal_distance: [12.0, 20.0]  # CrowdNav's circle crossing (authors: goals >= 5 m away);
                             # gives Table II's path length and robot-robot encounters
max_range: 7.0               # §V-A
