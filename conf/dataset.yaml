# coopuq-dataset build [key=value ...]   e.g. scale=smoke out=/tmp/ds seed=1 workers=4
defaults:
  - scale: demo
  - data: default
  - _self_

seed: 0
out: runs/datasets/${scale.name}-seed${seed}
workers: ${data.workers}   # build processes; `workers=N` is short for `data.workers=N`
