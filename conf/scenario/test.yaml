# In-distribution test (§V-A): the training layouts with 7-10 pedestrians.
scenario: test
layouts: [office, corner, hall]
num_robots: 3
num_pedestrians: [7, 10]
pedestrian_radius: [0.3, 0.4]
pedestrian_speed: [0.8, 1.5]
goal_interval: [3.0, 5.0]
max_range: 7.0
