# The default: minutes on a 2-core laptop.
name: demo
episodes: 20
max_steps: 400
render_size: 480
