# python -m coopuq.run [scenario=...] [scale=...] [seed=...]
# The main job: simulate episodes of the scenario with the NavMesh goal-seeking policy, render the
# first one, and print every robot's events and the episode statistics.
defaults:
  - scenario: test
  - scale: demo
  - _self_

seed: 0
policy: navmesh          # the goal-seeking baseline: shortest paths on the static map
render:
  enabled: true
  format: gif            # gif, or mp4 with `pip install coopuq[video]`
  episodes: 1            # how many of the first episodes to render
out_dir: ${hydra:runtime.output_dir}

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
