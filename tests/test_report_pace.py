"""The sweep's pace line: the job count of a basic sweep and the estimate, by hand."""

from coopuq.report.pace import job_name, pace_line, sweep_plan


def test_the_job_count_is_the_product_of_the_sweeps():
    assert sweep_plan(["fusion=early,late,none"]) == (3, ("fusion",))
    assert sweep_plan(["fusion=early,late,none", "rl.seed=range(2)", "scale=smoke"]) == (
        6,
        ("fusion", "rl.seed"),
    )
    assert sweep_plan(["scale=smoke"]) == (1, ())
    assert sweep_plan([]) == (1, ())


def test_a_job_is_named_by_its_swept_keys():
    task = ["scale=smoke", "fusion=late", "+rl.seed=1", "threads=1"]
    assert job_name(task, ("fusion", "rl.seed")) == "fusion=late, +rl.seed=1"
    assert job_name(["scale=smoke"], ()) == "scale=smoke"


def test_the_command_line_replaces_the_configs_sweep_of_the_same_key():
    params = {"fusion": "none,late,early", "policy": "navmesh,coopuq", "rl.seed": "0,1,2"}
    assert sweep_plan([], params)[0] == 18
    assert sweep_plan(["rl.seed=0"], params) == (6, ("fusion", "policy"))
    assert sweep_plan(["policy=coopuq,perception,prediction"], params)[0] == 27


def test_an_override_hydra_would_refuse_gives_no_count():
    assert sweep_plan(["fusion=early,,"]) == (None, ())


def test_the_estimate_is_the_mean_job_time_times_the_jobs_left():
    # 2 of 5 jobs took 600 s in all: 3 left at 300 s each → 15 min
    line = pace_line(2, 5, 420.0, 600.0, "fusion=late")
    assert (
        line == "sweep    job 2/5 done (fusion=late) in 7.0 min; 10 min so far, about 15 min to go"
    )
    assert pace_line(3, 3, 60.0, 1800.0, "fusion=none").endswith("30 min so far")
    assert "job 1/? done" in pace_line(1, None, 30.0, 30.0, "x=1")


def test_the_callback_prints_a_line_after_every_job_of_a_basic_sweep(capsys):
    """The callback as Hydra's basic launcher calls it (the slow smoke sweep of
    tests/test_pipeline.py checks the lines of a real multirun)."""
    from omegaconf import OmegaConf

    from coopuq.report.callback import ReportCallback

    def config(task, launcher="hydra._internal.core_plugins.basic_launcher.BasicLauncher"):
        return OmegaConf.create(
            {
                "hydra": {
                    "launcher": {"_target_": launcher},
                    "sweeper": {"params": {"rl.seed": "0,1"}},
                    "overrides": {"task": task},
                    "job": {"name": "run"},
                }
            }
        )

    callback = ReportCallback()
    callback.on_multirun_start(config(["fusion=early,late", "scale=smoke"]))
    for fusion in ("early", "late"):
        for seed in (0, 1):
            job = config(["scale=smoke", f"fusion={fusion}", f"rl.seed={seed}"])
            callback.on_job_start(job)
            callback.on_job_end(job, None)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4
    assert lines[0].startswith("sweep    job 1/4 done (fusion=early, rl.seed=0) in 0.0 min")
    assert "to go" in lines[2] and "to go" not in lines[3]
    assert lines[3].startswith("sweep    job 4/4 done (fusion=late, rl.seed=1)")

    other = ReportCallback()  # joblib, submitit: the jobs run elsewhere, nothing is printed
    other.on_multirun_start(config(["fusion=early,late"], launcher="hydra_plugins.joblib.X"))
    other.on_job_start(config(["fusion=early"]))
    other.on_job_end(config(["fusion=early"]), None)
    assert capsys.readouterr().out == ""
