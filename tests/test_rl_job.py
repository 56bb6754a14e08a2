"""job=policy from the command line: it trains, caches, resumes after SIGKILL, refuses bad input."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coopuq import run as coopuq_run

PERCEPTION = ["job=policy", "scale=smoke", "policy=perception", "fusion=none", "threads=1"]


pytestmark = pytest.mark.usefixtures("keep_torch_threads")


def main(monkeypatch, capsys, tmp_path: Path, *overrides: str) -> tuple[int, str]:
    argv = ["coopuq.run", f"cache_dir={tmp_path / 'cache'}", f"hydra.run.dir={tmp_path / 'run'}"]
    monkeypatch.setattr(sys, "argv", [*argv, *overrides])
    try:
        coopuq_run.main()
    except SystemExit as exit_info:
        return exit_info.code, capsys.readouterr().err
    return 0, capsys.readouterr().err


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        (["policy.obs=lidar"], "policy.obs"),
        (["policy=coopuq", "fusion=none"], "needs fusion=early or fusion=late, got fusion=none"),
        (["algo.lagrange.cost_limit=-1"], "cost_limit"),
    ],
)
def test_bad_policy_options_are_one_line_and_exit_2(
    monkeypatch, capsys, tmp_path, overrides, needle
):
    status, err = main(monkeypatch, capsys, tmp_path, "job=policy", "scale=smoke", *overrides)
    assert status == 2, err
    assert needle in err and err.count("\n") == 1, err
    assert not (tmp_path / "cache").exists()  # refused before anything was built


EXPECTED = {  # method -> (algorithm, observation, (map frames, map channels))
    "perception": ("mappo", "perception", (5, 1)),
    "prediction": ("mappo", "prediction", (6, 1)),
    "cmarl_uncertainty": ("mappo_lag", "uncertainty", (6, 2)),
    "coopuq": ("mappo_lag", "uncertainty", (6, 2)),
}
TABLE_II = [
    (m, f) for m in EXPECTED for f in ("none", "late", "early") if (m, f) != ("coopuq", "none")
]


def check_composes(method: str, fusion: str) -> None:
    from coopuq.jobs.config import compose
    from coopuq.jobs.policy import setup_for

    algo, obs, maps = EXPECTED[method]
    cfg = compose(["job=policy", f"policy={method}", f"fusion={fusion}", "out_dir=/tmp/x"])
    setup = setup_for(cfg)
    assert (cfg.algo.name, setup.observation.obs) == (algo, obs)
    assert (setup.net.map_frames, setup.net.map_channels) == maps
    assert setup.aggregate == (
        "uncertainty" if method == "coopuq"
        else "max" if fusion == "late" and obs != "perception" else "none"
    )  # fmt: skip


def test_table_ii_methods_compose_with_their_algorithm_and_algo_overrides_it():
    from coopuq.jobs.config import compose

    check_composes("perception", "none")
    check_composes("coopuq", "early")
    assert compose(["job=policy", "policy=coopuq", "algo=mappo", "out_dir=/x"]).algo.name == "mappo"


@pytest.mark.slow
@pytest.mark.parametrize(("method", "fusion"), TABLE_II)
def test_every_table_ii_combination_composes(method, fusion):
    check_composes(method, fusion)


@pytest.mark.slow
def test_perception_policy_trains_from_the_command_line_and_is_reused(
    monkeypatch, capsys, tmp_path
):
    status, err = main(monkeypatch, capsys, tmp_path, *PERCEPTION, "rl.progress=false")
    assert status == 0, err
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["job"] == "policy" and metrics["iterations"] == 2 and not metrics["reused"]
    assert (tmp_path / "run" / "learning_curves.png").is_file()
    # reused from the cache, and evaluated: the saved policy loads against the live config
    status, err = main(
        monkeypatch, capsys, tmp_path, *PERCEPTION, "rl.progress=false", "rl.eval_episodes=2"
    )
    assert status == 0, err
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["reused"] and metrics["eval"]["trained"]["episodes"] == 2


@pytest.mark.slow
def test_a_run_killed_with_sigkill_resumes_and_ends_as_the_uninterrupted_one(tmp_path):
    args = [*PERCEPTION, "rl.total_env_steps=160", "rl.progress=false", "rl.plot=false"]

    def command(root):
        return [sys.executable, "-m", "coopuq.run", *args, f"cache_dir={root}/cache",
                f"hydra.run.dir={root}/run"]  # fmt: skip

    whole = subprocess.run(command(tmp_path / "whole"), capture_output=True, text=True, timeout=600)
    assert whole.returncode == 0, whole.stderr
    cut = tmp_path / "cut"
    proc = subprocess.Popen(command(cut), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    while not list(cut.glob("cache/policy-*/checkpoints/iter-000002.json")):
        assert proc.poll() is None and time.time() < deadline, "no checkpoint before the end"
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    again = subprocess.run(command(cut), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert "resuming from iteration" in again.stdout
    (a,) = (tmp_path / "whole" / "cache").glob("policy-*/policy.pt")
    (b,) = (cut / "cache").glob("policy-*/policy.pt")
    assert a.read_bytes() == b.read_bytes()
