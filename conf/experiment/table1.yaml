# @package _global_
# Table I: the three cooperation settings, evaluated over the paper's three test seeds.
#   python -m coopuq.run experiment=table1 [scale=...]
defaults:
  - override /fusion: early

job: predict

eval:
  seeds: [0, 1, 2]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      fusion: early,late,none
