# Out of distribution (b): denser crowds, 12-15 pedestrians on the training layouts.
scenario: dense_crowd
layouts: [office, corner, hall]
num_robots: 3
num_pedestrians: [12, 15]
pedestrian_radius: [0.3, 0.4]
pedestrian_speed: [0.8, 1.5]
goal_interval: [3.0, 5.0]
max_range: 7.0
