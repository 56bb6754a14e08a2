# @package _global_
# scale=demo: the dataset of the default demo (minutes on a laptop).
# Picked by conf/scale/demo.yaml and by `coopuq-dataset build scale=demo`.
scale: demo            # the preset's name (runs/datasets/<scale>-seed<seed>)
dataset:
  episodes: {train: 32, val: 4, test: 6}
  steps: 400
  episodes_per_shard: 4
