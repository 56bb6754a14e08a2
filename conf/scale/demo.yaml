# The default: minutes on a 2-core laptop.
name: demo
episodes: 20
max_steps: 400
render_size: 480
dataset:
  episodes: {train: 32, val: 4, test: 6}
  steps: 400
  episodes_per_shard: 4
predictor: demo
train: {max_steps: 2000, batch_size: 16, max_time_s: 320, lr: 0.003, val_every: 400, val_windows: 64}
eval: {windows: 300, batch_size: 32, samples: 4, fps_windows: 20, fps_repeats: 3, bandwidth_steps: 50}
