# Training (§V-A): three robots, the three fixed layouts, 5-10 pedestrians,
# pedestrian radius 0.3-0.4 m, max speed 0.8-1.5 m/s, a new goal every 3-5 s.
scenario: train
layouts: [office, corner, hall]
num_robots: 3
num_pedestrians: [5, 10]
pedestrian_radius: [0.3, 0.4]
pedestrian_speed: [0.8, 1.5]
goal_interval: [3.0, 5.0]
max_range: 7.0
