# Seconds: for tests and CI.
name: smoke
episodes: 1
max_steps: 60
render_size: 320
