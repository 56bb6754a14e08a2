# Out of distribution (c): rushing pedestrians, maximum speeds up to 2 m/s (drawn in 1.0-2.0 m/s),
# test crowd size (7-10) on the training layouts.
scenario: rushing
layouts: [office, corner, hall]
num_robots: 3
num_pedestrians: [7, 10]
pedestrian_radius: [0.3, 0.4]
pedestrian_speed: [1.0, 2.0]
goal_interval: [3.0, 5.0]
max_range: 7.0
