# @package _global_
# Seconds: for tests and CI. A preset: it picks the predictor and sets the sizes of the other
# groups; any of them can still be overridden (`scale=smoke train.max_steps=10`).
defaults:
  - /dataset/size: smoke     # conf/dataset/size/smoke.yaml: the dataset, and `scale: smoke`
  - override /net: smoke
  - override /predictor: smoke

train: {max_steps: 6, batch_size: 4, val_every: 6, val_windows: 8}
eval: {windows: 24, batch_size: 8, samples: 2, fps_windows: 3, fps_repeats: 2, bandwidth_steps: 5}
scenario: {max_steps: 60}                  # job=episodes: 6 s episodes
episodes: {count: 1, render: {size: 320}}
rl:
  num_envs: 2
  rollout: 20
  total_env_steps: 80
  checkpoint_every: 1
  max_steps: 60
  decision_interval: 2
  teacher: {name: orca, rounds: 1, rollout: 10, epochs: 1, minibatches: 1, critic_iterations: 1}
algo: {chunk: 10, minibatches: 2, epochs: 2}
policy: {samples: 2, decoder: direct}
navigate: {episodes: 2, num_envs: 2, max_steps: 60}  # per scenario and training seed
