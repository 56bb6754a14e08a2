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
    assert line == "sweep    job 2/5 done (fusion=late) in 7.0 min; 10 min so far, about 15 min to go"
    assert pace_line(3, 3, 60.0, 1800.0, "fusion=none").endswith("30 min so far")
    assert "job 1/? done" in pace_line(1, None, 30.0, 30.0, "x=1")


def test_a_multirun_prints_its_pace_after_every_job(tmp_path):
    import subprocess
    import sys

    r = subprocess.run(
        [
            sys.executable, "-m", "coopuq.run", "-m", "job=episodes", "scale=smoke",
            "episodes.count=1", "episodes.render.enabled=false", "seed=0,1",
            f"hydra.sweep.dir={tmp_path / 'sweep'}", f"cache_dir={tmp_path / 'cache'}",
        ],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("sweep    job")]
    assert len(lines) == 2, r.stdout[-2000:]
    assert lines[0].startswith("sweep    job 1/2 done (seed=0) in ") and "to go" in lines[0]
    assert lines[1].startswith("sweep    job 2/2 done (seed=1) in ") and "to go" not in lines[1]
