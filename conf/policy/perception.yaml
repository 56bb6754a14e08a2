# @package _global_
# Table II "Perception only": the past 5 grids (early fusion: the early-fused grids; late: the
# max of the neighbours' grids warped into the ego frame), no predictor, MAPPO.
defaults:
  - override /algo: mappo
policy: {method: perception, obs: perception, uncertainty_fusion: false}
