# The paper's sizes (1,000 test episodes per seed).
name: paper
episodes: 1000
max_steps: 400
render_size: 640
dataset:
  # the paper: 361,152 training and 30,498 test samples; 1,173 windows per 400-step episode
  episodes: {train: 308, test: 26}
  steps: 400
  episodes_per_shard: 8
