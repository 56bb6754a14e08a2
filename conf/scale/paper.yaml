# The paper's sizes (1,000 test episodes per seed).
name: paper
episodes: 1000
max_steps: 400
render_size: 640
