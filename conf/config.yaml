# python -m coopuq.run [-m] [job=NAME] [GROUP=OPTION ...] [key=value ...]   (`coopuq --help`)
#   job=paper (default): one fusion mode's whole pipeline: Table I's rows (job=predict), the
#     mode's policies trained and evaluated (job=navigate), NavMesh with fusion=none;
#     `-m fusion=early,late,none` (make demo) writes Table I, Table II, Fig. 3-5 when it ends.
#   job=predict: Table I for one fusion mode: dataset (cached) -> predictor training (cached) ->
#     evaluation -> metrics.json; `-m job=predict fusion=early,late,none` writes table1.*.
#   job=episodes: simulate `scenario` episodes with `episodes.policy`, render the first, print
#     every robot's events and the navigation statistics.
#   job=policy: train a Table II method's policy (`policy=perception|prediction|
#     cmarl_uncertainty|coopuq`, `fusion=none|late|early`) with MAPPO or MAPPO-Lagrangian;
#     cached, resumable, writes progress.csv, learning_curves.png and metrics.json.
#   job=navigate: evaluate a Table II method (trained first if not cached), NavMesh or ORCA on
#     the test world and the three OOD worlds.
# Every option is typed: the schema is coopuq.jobs.config.RunConfig, whose nodes are the
# project's config dataclasses (EnvConfig, DatasetConfig, PredictorConfig, TrainConfig, ...);
# an option not set in these files has the default written there. `coopuq --cfg job` prints
# the whole composed config: every key that can be overridden.
defaults:
  - coopuq_config          # the schema (ConfigStore)
  - scenario: test         # the world of job=episodes (EnvConfig)
  - dataset: default       # the predictor dataset (DatasetConfig)
  - predictor: demo        # SOGMP++ widths: smoke, demo, paper (PredictorConfig's presets)
  - train: default         # TrainConfig
  - eval: default          # EvalConfig
  - fusion: early          # job=predict: the cooperation (FusionConfig); job=policy: the predictor's
  - algo: mappo            # job=policy: mappo, mappo_lag (AlgoConfig; each policy picks one)
  - net: demo              # job=policy: the policy network's widths (PolicyNetConfig's presets)
  - policy: coopuq         # job=policy: the Table II method (PolicyConfig; sets algo)
  - scale: demo            # sizes of everything: smoke, demo, cpu, paper (sets the groups above)
  - _self_
  - experiment: null
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - override hydra/help: coopuq

out_dir: ${hydra:runtime.output_dir}
predictor:                 # the predictor forecasts the dataset's windows
  past: ${dataset.past}
  future: ${dataset.future}

hydra:
  run:
    dir: runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: runs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}-${job}-${fusion.mode}
  job:
    chdir: false
  callbacks:
    reports:
      _target_: coopuq.report.callback.ReportCallback
