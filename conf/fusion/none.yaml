# No cooperation: the SOGMP++ baseline on the robot's own scans.
mode: none
aggregates: [none]
