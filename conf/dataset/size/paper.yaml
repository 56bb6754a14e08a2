# @package _global_
# scale=paper: the paper's dataset size.
# Picked by conf/scale/paper.yaml and by `coopuq-dataset build scale=paper`.
scale: paper            # the preset's name (runs/datasets/<scale>-seed<seed>)
dataset:
  # the paper: 361,152 training and 30,498 test samples; 1,173 windows per 400-step episode
  episodes: {train: 308, val: 26, test: 26}
  steps: 400
  episodes_per_shard: 8
