# @package _global_
# The paper's sizes (1,000 test episodes per seed) and SOGMP++ widths. A preset: it picks the
# predictor and sets the sizes of the other groups; any of them can still be overridden.
defaults:
  - override /predictor: paper

scale: paper
dataset:
  # the paper: 361,152 training and 30,498 test samples; 1,173 windows per 400-step episode
  episodes: {train: 308, test: 26}
  steps: 400
  episodes_per_shard: 8
train: {max_steps: 100000, batch_size: 64, val_every: 5000, val_windows: 4096}
eval: {windows: 1000000, batch_size: 64, samples: 16, fps_windows: 200, fps_repeats: 3, bandwidth_steps: 400}
scenario: {max_steps: 400}
episodes: {count: 1000, render: {size: 640}}
