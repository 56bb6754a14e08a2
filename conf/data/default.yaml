# The predictor dataset (§V-A): three robots among 10-15 pedestrians on the three training
# layouts at 10 Hz; its size comes from `scale.dataset`.
scenario: train
env:                      # EnvConfig overrides on top of the scenario
  num_pedestrians: [10, 15]
collect:
  noise: 0.15             # m/s velocity noise while goal seeking
  explore_prob: 0.3       # share of 3-8 s segments spent exploring
  segment: [3.0, 8.0]
  explore_speed: [0.2, 1.0]
window:
  past: 5                 # τ
  future: 5               # h
workers: 2                # build processes
