# An overnight workstation run.
name: cpu
episodes: 200
max_steps: 400
render_size: 640
dataset:
  episodes: {train: 160, val: 16, test: 16}
  steps: 400
  episodes_per_shard: 8
predictor: demo
train: {max_steps: 20000, batch_size: 32, val_every: 2000, val_windows: 1024}
eval: {windows: 10000, batch_size: 32, samples: 8, fps_windows: 100, fps_repeats: 3, bandwidth_steps: 200}
