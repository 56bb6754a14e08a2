# @package _global_
# scale=smoke: the dataset of the tests (seconds).
# Picked by conf/scale/smoke.yaml and by `coopuq-dataset build scale=smoke`.
scale: smoke            # the preset's name (runs/datasets/<scale>-seed<seed>)
dataset:
  episodes: {train: 2, val: 1, test: 1}
  steps: 60
  episodes_per_shard: 1
