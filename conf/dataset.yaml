# coopuq-dataset build [scale=demo] [out=DIR] [seed=0] [workers=2] [dataset.KEY=VALUE ...]
# The nodes of `coopuq`'s config that a dataset build reads (schema: BuildConfig in
# coopuq/data/build_config.py, which `coopuq`'s RunConfig extends); `scale=NAME` picks the
# dataset size of the preset NAME, conf/dataset/size/NAME.yaml.
defaults:
  - coopuq_dataset_config   # the schema (ConfigStore)
  - dataset: default        # the predictor dataset (DatasetConfig)
  - dataset/size: demo      # scale=NAME picks conf/dataset/size/NAME.yaml
  - _self_
