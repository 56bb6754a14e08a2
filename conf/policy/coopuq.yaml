# @package _global_
# Table II "CMARL with uncertainty fusion" (with fusion=early: CoopUQ): forecasts and
# uncertainty maps fused by eq. 10-11, MAPPO-Lagrangian on the cost of eq. 12.
defaults:
  - override /algo: mappo_lag
policy: {method: coopuq, obs: uncertainty, uncertainty_fusion: true}
