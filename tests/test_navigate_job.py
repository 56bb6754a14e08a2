"""job=navigate and job=paper: their options, the same episodes for every method, the
pipeline's stages, and a baseline evaluated end to end."""

import json
import subprocess
import sys

import numpy as np
import pytest

from coopuq.jobs.config import compose
from coopuq.jobs.methods import method_config
from coopuq.jobs.navigate import NavigateConfig, baseline_episodes
from coopuq.jobs.paper import stages
from coopuq.sim.scenarios import load_scenario

OUT = "out_dir=/tmp/coopuq-navigate-test"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"scenarios": ()}, "navigate.scenarios must be a non-empty list"),
        ({"scenarios": ("test", "moon")}, "unknown scenario 'moon'"),
        ({"scenarios": ("test", "test")}, "lists a scenario twice"),
        ({"episodes": 0}, "navigate.episodes"),
        ({"delay": -1}, "navigate.delay"),
    ],
)
def test_bad_navigate_options_are_one_line_naming_the_option(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NavigateConfig(**kwargs)


def test_every_baseline_meets_the_same_episodes():
    options = NavigateConfig(episodes=2, seed=3)
    env = load_scenario("test", max_steps=5)
    first = {}
    for method in ("navmesh", "orca"):
        eps = baseline_episodes(method, env, options, lambda ep: None)
        first[method] = [ep.poses[0] for ep in eps]
    for a, b in zip(first["navmesh"], first["orca"], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first["navmesh"][0], first["navmesh"][1])


def test_a_baseline_has_nothing_to_train():
    from coopuq.jobs.policy import prepare

    with pytest.raises(ValueError, match="policy=navmesh is a baseline"):
        prepare(compose(["job=policy", "policy=navmesh", OUT]))


def test_a_method_file_sets_the_method_and_its_algorithm_and_keeps_the_scale_s_settings():
    cfg = compose(["scale=smoke", OUT])
    policy, algo = method_config("prediction", cfg.policy, cfg.algo)
    assert (policy.method, policy.obs, algo.name) == ("prediction", "prediction", "mappo")
    assert policy.samples == cfg.policy.samples == 2 and algo.epochs == cfg.algo.epochs == 2
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        method_config("nope", cfg.policy, cfg.algo)


def _plan(*overrides):
    return {name: sub for name, _, sub in stages(compose(["scale=smoke", OUT, *overrides]))}


def test_the_pipeline_of_each_mode_runs_its_table_ii_rows():
    none = _plan("fusion=none")
    assert list(none) == ["predict", "navigate-cmarl_uncertainty-seed0", "navigate-navmesh"]
    trained = none["navigate-cmarl_uncertainty-seed0"]
    assert (trained.job, trained.policy.method, trained.algo.name) == (
        "navigate",
        "cmarl_uncertainty",
        "mappo_lag",
    )
    assert trained.out_dir.endswith("navigate-cmarl_uncertainty-seed0")
    early = _plan("fusion=early", "paper.seeds=[0,1]", "paper.episodes=7")
    assert list(early) == ["predict", "navigate-coopuq-seed0", "navigate-coopuq-seed1"]
    assert early["navigate-coopuq-seed1"].rl.seed == 1
    assert early["navigate-coopuq-seed1"].navigate.episodes == 7
    assert list(_plan("fusion=middle")) == ["predict"]
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        _plan("paper.methods=[nope]")


@pytest.mark.usefixtures("keep_torch_threads")
def test_a_baseline_pipeline_writes_table_ii_and_fig_3(tmp_path, monkeypatch):
    """The shortest pipeline: no Table I, no policy, NavMesh on two worlds (a single run
    reports into its own directory); in process, through the CLI's entry point."""
    from coopuq import run as coopuq_run

    out = tmp_path / "run"
    argv = [
        "coopuq.run", "scale=smoke", "fusion=none", "threads=1", "paper.table1=false",
        "paper.methods=[]", "navigate.episodes=1", "navigate.max_steps=30",
        "navigate.scenarios=[test,rushing]", f"cache_dir={tmp_path / 'cache'}",
        f"hydra.run.dir={out}",
    ]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    coopuq_run.main()
    metrics = json.loads((out / "navigate-navmesh" / "metrics.json").read_text())
    assert metrics["job"] == "navigate" and set(metrics["scenarios"]) == {"test", "rushing"}
    sr = metrics["scenarios"]["test"]["metrics"]["SR"]
    assert sr["n"] == 3 and len(sr["per_robot"]) == 3 and sr["ci95"][0] <= sr["mean"]
    outcomes = metrics["scenarios"]["test"]["per_robot"]
    assert len(outcomes) == 1 and len(outcomes[0]) == 3
    with np.load(out / "navigate-navmesh" / "trajectories_test.npz", allow_pickle=False) as z:
        assert z["poses"].shape[0] == 1 and z["poses"].shape[2:] == (3, 3)
        assert list(z["end_step"][0]) == [
            round(r["time"] / 0.1) for r in outcomes[0]
        ]  # the episode's own record of when each robot ended
    assert metrics["policy_env_steps"] is None  # a baseline trains nothing
    assert (out / "table2.md").is_file() and (out / "fig3.png").is_file()
    table2 = (out / "table2.md").read_text()
    assert (
        "NavMesh" in table2
        and "**Table II** (the test scenario, in distribution) at scale `smoke`" in table2
    )
    assert "no learned policy in this table" in table2 and "episodes of 30 steps (3 s)" in table2


def test_a_learned_policy_s_budget_and_curves_go_with_its_navigate_job(tmp_path):
    from coopuq.jobs.navigate import _copy_curves, _trained_steps

    policy_dir, out = tmp_path / "policy", tmp_path / "job"
    policy_dir.mkdir(), out.mkdir()
    assert _trained_steps(policy_dir) is None  # no progress.csv: not recorded
    (policy_dir / "progress.csv").write_text("iteration,env_steps\n1,800\n2,1600.0\n3,2400\n")
    assert _trained_steps(policy_dir) == 2400  # the last row's
    (policy_dir / "progress.csv").write_text("iteration,env_steps\n1,garbage\n")
    assert _trained_steps(policy_dir) is None
    _copy_curves(policy_dir, out)
    assert not (out / "learning_curves.png").exists()  # none to copy
    (policy_dir / "learning_curves.png").write_bytes(b"\x89PNG curves")
    _copy_curves(policy_dir, out)
    assert (out / "learning_curves.png").read_bytes() == b"\x89PNG curves"


@pytest.mark.parametrize(
    "overrides, reason",
    [
        (["policy=navmesh", "fusion=early"], "evaluated once, with fusion=none and rl.seed=0"),
        (["policy=navmesh", "fusion=none", "rl.seed=1"], "evaluated once"),
        (["policy=coopuq", "fusion=none"], "needs fusion=early or late"),
        (["policy=prediction", "fusion=middle"], "a Table I mode"),
        (["policy=navmesh", "fusion=none"], None),
        (["policy=coopuq", "fusion=late", "rl.seed=2"], None),
    ],
)
def test_the_table2_grid_skips_the_points_that_are_no_table_ii_row(overrides, reason):
    from coopuq.jobs.navigate import not_a_table_ii_row

    cfg = compose(["experiment=table2", "scale=smoke", OUT, *overrides])
    assert cfg.job == "navigate"
    got = not_a_table_ii_row(cfg, grid=True)
    assert got is None if reason is None else reason in got
    if cfg.policy.is_baseline:  # a single run evaluates a baseline whatever fusion says
        assert not_a_table_ii_row(cfg, grid=False) is None


@pytest.mark.slow
def test_two_concurrent_jobs_that_need_one_predictor_train_it_once(tmp_path):
    """Two seeds of a Table II grid started at once (what hydra/launcher=joblib does): the
    shared dataset and predictor are built once under the cache's lock, the policies twice."""
    cache = tmp_path / "cache"

    def start(seed):
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "coopuq.run",
                "job=navigate",
                "scale=smoke",
                "policy=prediction",
                "fusion=none",
                f"rl.seed={seed}",
                "threads=1",
                "navigate.episodes=1",
                "navigate.max_steps=20",
                "navigate.scenarios=[test]",
                f"cache_dir={cache}",
                f"hydra.run.dir={tmp_path / f'run{seed}'}",
            ],  # fmt: skip
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    procs = [start(0), start(1)]
    for p in procs:
        _, err = p.communicate(timeout=1200)
        assert p.returncode == 0, err[-2000:]
    entries = sorted(d.name.rsplit("-", 1)[0] for d in cache.iterdir() if d.is_dir())
    assert entries == ["dataset", "policy-prediction", "policy-prediction", "predictor-none"]
    for seed in (0, 1):
        metrics = json.loads((tmp_path / f"run{seed}" / "metrics.json").read_text())
        assert metrics["seed"] == seed and metrics["trained_now"]
