# An overnight workstation run.
name: cpu
episodes: 200
max_steps: 400
render_size: 640
dataset:
  episodes: {train: 160, test: 16}
  steps: 400
  episodes_per_shard: 8
