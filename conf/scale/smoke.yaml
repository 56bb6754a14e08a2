# Seconds: for tests and CI.
name: smoke
episodes: 1
max_steps: 60
render_size: 320
dataset:
  episodes: {train: 2, val: 1, test: 1}
  steps: 60
  episodes_per_shard: 1
predictor: smoke
train: {max_steps: 6, batch_size: 4, val_every: 6, val_windows: 8}
eval: {windows: 24, batch_size: 8, samples: 2, fps_windows: 3, fps_repeats: 2, bandwidth_steps: 5}
