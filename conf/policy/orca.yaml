# @package _global_
# ORCA, privileged (not in the paper): reciprocal avoidance with the pedestrians' TRUE positions
# and velocities, CrowdNav's upper reference (coopuq.baselines.orca). A baseline: job=navigate
# evaluates it, there is nothing to train.
policy: {method: orca, obs: perception, uncertainty_fusion: false}
