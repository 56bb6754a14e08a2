# @package _global_
# Table II "NavMesh": the shortest path on the static map, blind to everyone else
# (coopuq.baselines.navmesh). A baseline: job=navigate evaluates it, there is nothing to train.
policy: {method: navmesh, obs: perception, uncertainty_fusion: false}
