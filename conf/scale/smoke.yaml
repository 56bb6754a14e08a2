# Seconds: for tests and CI.
name: smoke
episodes: 1
max_steps: 60
render_size: 320
dataset:
  episodes: {train: 2, test: 1}
  steps: 60
  episodes_per_shard: 1
