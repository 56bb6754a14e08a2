# Out of distribution (a): a freshly generated layout per episode, with obstacle shapes and
# orientations unlike the training layouts; test crowd (7-10 pedestrians).
scenario: unseen_layouts
layouts: [generated]
num_robots: 3
num_pedestrians: [7, 10]
pedestrian_radius: [0.3, 0.4]
pedestrian_speed: [0.8, 1.5]
goal_interval: [3.0, 5.0]
max_range: 7.0
