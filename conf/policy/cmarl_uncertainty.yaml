# @package _global_
# Table II "CMARL with uncertainty": forecasts and the ego's own uncertainty maps (eq. 9),
# MAPPO-Lagrangian on the cost of eq. 12.
defaults:
  - override /algo: mappo_lag
policy: {method: cmarl_uncertainty, obs: uncertainty, uncertainty_fusion: false}
