# @package _global_
# The default: minutes on a 2-core laptop. A preset: it picks the predictor and sets the sizes
# of the other groups; any of them can still be overridden (`train.max_steps=500`).
defaults:
  - /dataset/size: demo     # conf/dataset/size/demo.yaml: the dataset, and `scale: demo`
  - override /net: demo
  - override /predictor: demo

# Training is budgeted in steps, so the same commit and seed give the same model; max_time_s
# is only a guard against a machine far slower than this one (it says so when it fires).
train: {max_steps: 500, batch_size: 16, max_time_s: 900, lr: 0.003, val_every: 400, val_windows: 64}
eval: {windows: 300, batch_size: 32, samples: 4, fps_windows: 20, fps_repeats: 3, bandwidth_steps: 50}
scenario: {max_steps: 400}                 # job=episodes: 40 s episodes
episodes: {count: 20, render: {size: 480}}
# Learning on two cores (issue 18; each measured in the README, "Navigation policies"; the
# paper's values are scale=paper's): a decision every 2 world steps (0.2 s, the authors' Unity
# step), 2 epochs of 2 minibatches (MAPPO's reference code: few, large minibatches), a critic
# that shares the actor's map encoder (net demo), the direct decoder in the loop, and a warm
# start: DAgger on the privileged ORCA robot before MAPPO(-Lagrangian).
rl:
  num_envs: 8
  rollout: 100
  total_env_steps: 150000
  predictor_env_steps: 40000
  checkpoint_every: 10
  decision_interval: 2
  teacher: {name: orca, rounds: 6, rollout: 200, epochs: 4, minibatches: 4}
algo: {epochs: 2, minibatches: 2}
policy: {decoder: direct}
navigate: {episodes: 100, num_envs: 10}  # per scenario and training seed
# make demo: the learned rows are the shipped policies (coopuq/shipped/, trained at this
# preset's full budget) evaluated on 20 full-length episodes per world; a row without one
# trains for 2,400 decisions only (paper.pretrained=false: every row), a check of the
# pipeline, not a result (the cpu and paper presets train and evaluate at their sizes)
paper: {policy_env_steps: 2400, episodes: 20, max_steps: null, policy_decoder: direct}
