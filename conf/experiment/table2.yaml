# @package _global_
# Table II as a grid: one Hydra job per (fusion, method, training seed), each training its
# policy (cached) and evaluating it in and out of distribution; the report merges the seeds.
#   python -m coopuq.run experiment=table2 [scale=...] [hydra/launcher=joblib]
# Points that are no Table II row (CoopUQ without cooperation, NavMesh under early/late or a
# second seed) are skipped with one line. Jobs share the artifact cache under its lock, so a
# predictor or a dataset several jobs need is built once.
job: navigate

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      fusion: none,late,early
      policy: navmesh,perception,prediction,cmarl_uncertainty,coopuq
      rl.seed: 0,1,2
