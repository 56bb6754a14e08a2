# The predictor dataset (§V-A): three robots among 10-15 pedestrians on the three training
# layouts at 10 Hz. Schema: DatasetConfig (coopuq/data/build.py); every field not set here has
# its default there (`coopuq --cfg job` prints them all). The scale presets set its size.
defaults:
  - /scenario@env: train       # its world: conf/scenario/train.yaml, as dataset.env
  - _self_

env:
  num_pedestrians: [10, 15]    # §V-A: the dataset's crowd
  max_steps: 1000000000        # an episode runs `steps` frames; the world never truncates it
seed: ${seed}
