# In-distribution test (§V-A): the training layouts with 7-10 pedestrians.
# The world is calibrated so that NavMesh reproduces Table II's NavMesh row
# (benchmarks/bench_calibration.py; README "Calibration"). Sources of each value:
scenario: test
layouts: [office, corner, hall]
arena: authors               # authors' Unity build: spawn areas 13x19, 15x17, 13x15 m
                             # (§V-A: 10-15 m, too small for Table II's 13.9 m NavMesh paths)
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
