# The default: minutes on a 2-core laptop.
name: demo
episodes: 20
max_steps: 400
render_size: 480
dataset:
  episodes: {train: 48, test: 8}
  steps: 400
  episodes_per_shard: 4
predictor: demo
train: {max_steps: 1500, batch_size: 32, max_time_s: 240, val_every: 500, val_windows: 256}
eval: {windows: 1500, batch_size: 32, samples: 4, fps_windows: 30, fps_repeats: 3, bandwidth_steps: 100}
