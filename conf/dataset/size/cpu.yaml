# @package _global_
# scale=cpu: the dataset of an overnight workstation run.
# Picked by conf/scale/cpu.yaml and by `coopuq-dataset build scale=cpu`.
scale: cpu            # the preset's name (runs/datasets/<scale>-seed<seed>)
dataset:
  episodes: {train: 160, val: 16, test: 16}
  steps: 400
  episodes_per_shard: 8
