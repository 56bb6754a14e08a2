# The default: minutes on a 2-core laptop.
name: demo
episodes: 20
max_steps: 400
render_size: 480
dataset:
  episodes: {train: 48, test: 8}
  steps: 400
  episodes_per_shard: 4
