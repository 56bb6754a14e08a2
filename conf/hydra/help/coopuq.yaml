# `coopuq --help` (and `python -m coopuq.run --help`): the jobs and the main config groups,
# instead of Hydra's default dump of the whole config. Selected in config.yaml's defaults.
app_name: coopuq
header: |-
  coopuq: cooperative, uncertainty-aware multi-robot social navigation (CoopUQ).

  Usage: coopuq [-m] [job=NAME] [GROUP=OPTION ...] [KEY=VALUE ...]
  (`python -m coopuq.run` takes the same arguments; -m sweeps comma-separated values)
footer: |-
  Examples:
    coopuq -m fusion=early,late,none scale=smoke          the whole paper in a few minutes
    coopuq -m job=predict fusion=early,late,none          Table I only
    coopuq job=predict fusion=early fusion.aggregates=[uncertainty]   CoopUQ's predictor
    coopuq job=episodes scenario=dense_crowd              NavMesh episodes in a dense crowd
    coopuq job=policy fusion=early policy=coopuq          train CoopUQ's policy (MAPPO-Lagrangian)
    coopuq job=policy fusion=none policy=perception       the perception-only policy (MAPPO)
    coopuq job=navigate fusion=early policy=coopuq        Table II's evaluation, test + OOD worlds
    coopuq job=navigate policy=navmesh                    the NavMesh baseline (policy=orca: ORCA)
    coopuq job=predict scale=smoke train.max_steps=10     any option, from the command line
    coopuq --cfg job [overrides]     the composed config: every key you can override
    coopuq --hydra-help              Hydra's own options (launchers, sweepers, logging)

  Outputs: one job writes runs/<date>/<time>/ (metrics.json, .hydra/ with the config). A sweep
  (-m) writes runs/multirun/<date>/<time>/: one <n>-<job>-<fusion>/ per job, and when it ends,
  from its predict jobs table1.{md,csv,tex} and fig4.png, from its navigate jobs (job=paper
  runs both) table2.{md,csv,tex}, fig3.png and fig5.gif. Datasets and checkpoints are cached in
  cache_dir (runs/cache), keyed by the config fields that define them (not workers, logging or
  devices).
  More: README.md, docs/conventions.md.
template: |-
  ${hydra.help.header}

  Jobs (job=NAME):
    paper      (default) the whole pipeline of one fusion mode: Table I's rows (job=predict),
               the mode's policies trained and evaluated (job=navigate), NavMesh with
               fusion=none; `-m fusion=early,late,none` writes Table I, Table II and Fig. 3;
               options under paper.* (methods, baselines, seeds, policy_env_steps, episodes)
    predict    Table I for one fusion mode: dataset (cached) -> predictor training
               (cached) -> evaluation -> metrics.json; a sweep over fusion writes table1.{md,csv,tex}
    episodes   simulate `scenario` episodes with `episodes.policy`, render the first, print
               every robot's events and the navigation statistics (SR, CR, TR, NT, PL, AA);
               its options: episodes.count, episodes.policy (navmesh, or orca: reciprocal
               avoidance with the pedestrians' true states, privileged),
               episodes.render.{enabled,format,size}; viewer=foxglove streams them live to
               the Foxglove app (pip install 'coopuq[foxglove]'; options live.host, live.port,
               live.pace=realtime|fast, live.wait_s, live.forecast)
    policy     train one Table II method's policy with the predictor in the loop (cached,
               resumable after a kill): progress.csv, learning_curves.png, metrics.json;
               options under policy.*, algo.*, net.*, cost.* (eq. 12) and rl.*;
               policy.shipped=true uses the repository's shipped policy instead
    ship       train (or reuse) one Table II policy as job=policy does and ship it under
               coopuq/shipped/ with its command, commit, wall time and training record
    navigate   evaluate one Table II method (training it first if it is not cached), NavMesh
               or ORCA on the test world and the three OOD worlds, the same episodes for
               every method: SR, CR, TR, NT, PL, AA, ITR, SD with intervals -> metrics.json;
               options under navigate.* (scenarios, episodes, seed, delay, personal_space);
               viewer=foxglove streams the episodes live (a trained policy's in one env)
    forecast   the predictor of `fusion` (cached, trained if missing) over one episode of a
               recording or dataset (forecast.input=PATH): forecasts, uncertainty, observed
               future and SSIM/IoU as MCAP for Foxglove (forecast.out=FILE.mcap)

  Main config groups (GROUP=OPTION):
    scale      a preset of sizes for every group: smoke (seconds), demo (default, minutes), cpu, paper
    fusion     the predictor's cooperation: none, early (default), late, middle
    scenario   the simulated world of job=episodes: test (default), train, unseen_layouts, ...
    experiment a whole run: table1 (job=predict over the paper's three test seeds), table2
               (job=navigate: fusion x method x seed, a sweep of its own), paper (the paper's
               sizes: scale=paper, three training seeds, 1,000 episodes per seed and world)
    dataset    the predictor dataset (its world: scenario@dataset.env=NAME, default train)
    predictor  the SOGMP++ widths: smoke, demo, paper (set by scale)
    train      the predictor's training (train.max_steps=, train.lr=, ...)
    eval       the evaluation (eval.windows=, eval.seeds=[0,1,2], ...)
    policy     job=policy/navigate: the Table II method: perception, prediction,
               cmarl_uncertainty, coopuq; job=navigate also navmesh, orca (baselines)
    algo       job=policy: mappo, mappo_lag (each policy picks its own; algo= overrides)
    net        job=policy: the policy network's widths: smoke, demo, paper (set by scale)
  Every option is typed and can be overridden (KEY=VALUE); `coopuq --cfg job` lists them.

  Every group and its options:
  $APP_CONFIG_GROUPS

  ${hydra.help.footer}
