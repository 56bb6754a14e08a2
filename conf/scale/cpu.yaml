# An overnight workstation run.
name: cpu
episodes: 200
max_steps: 400
render_size: 640
