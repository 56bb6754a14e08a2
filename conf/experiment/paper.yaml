# @package _global_
# The paper's sizes for the whole pipeline (a GPU cluster): the paper's scale, three training
# seeds, 1,000 test episodes per seed and scenario.
#   python -m coopuq.run experiment=paper [hydra/launcher=submitit_slurm ...]
defaults:
  - override /scale: paper

paper: {seeds: [0, 1, 2], episodes: 1000}
eval:
  seeds: [0, 1, 2]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      fusion: early,late,none
