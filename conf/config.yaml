# python -m coopuq.run [-m] [key=value ...]
#   job=predict (default): Table I for one fusion mode: dataset (cached) -> predictor training
#     (cached) -> evaluation -> metrics.json; `-m fusion=early,late,none` sweeps the modes and
#     writes table1.{md,csv,tex} into the sweep directory when the multirun ends.
#   job=episodes: simulate `scenario` episodes with the NavMesh policy, render the first, print
#     every robot's events and the navigation statistics.
defaults:
  - scenario: test
  - scale: demo
  - fusion: early
  - data: default
  - _self_
  - experiment: null
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - override hydra/help: coopuq

job: predict
seed: 0
threads: 2               # torch threads (2 is fastest on a 2-core machine)
cache_dir: runs/cache    # datasets and checkpoints, keyed by the config that defines them
out_dir: ${hydra:runtime.output_dir}

# job=episodes
policy: navmesh          # the goal-seeking baseline: shortest paths on the static map
render:
  enabled: true
  format: gif            # gif, or mp4 with `pip install coopuq[video]`
  episodes: 1            # how many of the first episodes to render

# job=predict (sizes come from scale.train / scale.eval)
train:
  max_delay: 2           # neighbour data 0-2 steps stale during training (delay augmentation)
  logger: csv            # csv, wandb (offline unless WANDB_MODE=online) or none
  num_workers: 0
  accelerator: auto
  devices: 1             # > 1 GPUs: Lightning DDP
  progress: true         # the training progress bar
eval:
  seeds: [0]
  delay: 2               # the paper's 200 ms
  pose_noise: 0.1        # m, localisation noise on shared poses
  heading_noise: 0.02    # rad

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}-${job}-${fusion.mode}
  job:
    chdir: false
  callbacks:
    table1:
      _target_: coopuq.report.callback.Table1Callback
