# @package _global_
# An overnight workstation run. A preset: it picks the predictor and sets the sizes of the
# other groups; any of them can still be overridden.
defaults:
  - /dataset/size: cpu     # conf/dataset/size/cpu.yaml: the dataset, and `scale: cpu`
  - override /net: demo
  - override /predictor: demo

train: {max_steps: 20000, batch_size: 32, val_every: 2000, val_windows: 1024}
eval: {windows: 10000, batch_size: 32, samples: 8, fps_windows: 100, fps_repeats: 3, bandwidth_steps: 200}
scenario: {max_steps: 400}
episodes: {count: 200, render: {size: 640}}
rl:  # learning on a CPU workstation: as the demo preset (conf/scale/demo.yaml), longer
  num_envs: 8
  rollout: 200
  total_env_steps: 1500000
  checkpoint_every: 5
  decision_interval: 2
  teacher: {name: orca, rounds: 10, rollout: 200, epochs: 4, minibatches: 4}
algo: {epochs: 2, minibatches: 2}
policy: {decoder: direct}
navigate: {episodes: 300, num_envs: 10}  # per scenario and training seed
# the orderings of Table II and Fig. 3 (two training seeds, 300 episodes per scenario); this
# is far beyond 2.5 h on two cores: see the README (Table II) for the measured rates
paper: {seeds: [0, 1], episodes: 300, policy_decoder: direct}
