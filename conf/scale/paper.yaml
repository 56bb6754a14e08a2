# @package _global_
# The paper's sizes (1,000 test episodes per seed) and SOGMP++ widths. A preset: it picks the
# predictor and sets the sizes of the other groups; any of them can still be overridden.
defaults:
  - /dataset/size: paper     # conf/dataset/size/paper.yaml: the dataset, and `scale: paper`
  - override /net: paper
  - override /predictor: paper

train: {max_steps: 100000, batch_size: 64, val_every: 5000, val_windows: 4096}
eval: {windows: 1000000, batch_size: 64, samples: 16, fps_windows: 200, fps_repeats: 3, bandwidth_steps: 400}
scenario: {max_steps: 400}
episodes: {count: 1000, render: {size: 640}}
rl: {num_envs: 10, rollout: 1000, total_env_steps: 1500000, checkpoint_every: 5}
policy: {samples: 8}
navigate: {episodes: 1000, num_envs: 10}  # per scenario and training seed
