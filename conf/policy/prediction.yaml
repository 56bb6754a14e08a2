# @package _global_
# Table II "Prediction": the current grid and the 5 forecasts (late fusion: max-fused), MAPPO.
defaults:
  - override /algo: mappo
policy: {method: prediction, obs: prediction, uncertainty_fusion: false}
