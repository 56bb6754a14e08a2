"""`python -m coopuq.run` end to end, its errors, and the configs shipped inside the wheel."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(args, cwd, **kw):
    return subprocess.run(
        [sys.executable, "-m", "coopuq.run", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=600,
        **kw,
    )


def test_main_job_renders_and_reports(tmp_path):
    out = tmp_path / "job"
    r = run(["job=episodes", "scale=smoke", "seed=4", f"hydra.run.dir={out}"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "episode 0: events" in r.stdout and "SR" in r.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "test" and metrics["episodes"] == 1
    assert 0.0 <= metrics["SR"] <= 1.0
    rates = sum(metrics[k] for k in ("SR", "CR_obs", "CR_npc", "CR_robot", "TR"))
    assert rates == pytest.approx(1.0)  # every robot ends in exactly one way
    assert (out / "episode_000.gif").stat().st_size > 1000
    assert (out / ".hydra" / "config.yaml").is_file()


def test_same_seed_same_metrics(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        r = run(
            ["job=episodes", "scale=smoke", "render.enabled=false", f"hydra.run.dir={d}"],
            cwd=tmp_path,
        )
        assert r.returncode == 0, r.stderr
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert ma == mb


@pytest.mark.parametrize(
    "override, needle",
    [
        ("scenario.num_pedestrians=[10,5]", "num_pedestrians must be a range"),
        ("render.format=avi", "render.format must be gif or mp4"),
        ("policy=teleport", "unknown policy 'teleport'"),
    ],
)
def test_bad_values_give_one_line_and_exit_2(tmp_path, override, needle):
    r = run(
        ["job=episodes", "scale=smoke", override, f"hydra.run.dir={tmp_path / 'x'}"], cwd=tmp_path
    )
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert lines[-1].startswith("coopuq: error:") and needle in lines[-1]
    assert "Traceback" not in r.stderr


def test_wheel_ships_the_configs(tmp_path):
    wheel_dir = tmp_path / "wheel"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--quiet",
            "-w",
            str(wheel_dir),
            str(ROOT),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if r.returncode != 0 and "hatchling" in r.stderr and "No matching distribution" in r.stderr:
        pytest.skip("no network to fetch the build backend")
    assert r.returncode == 0, r.stderr
    (wheel,) = wheel_dir.glob("coopuq-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "coopuq/conf/config.yaml" in names and "coopuq/conf/scenario/test.yaml" in names
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--quiet",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
        timeout=600,
    )
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    where = subprocess.run(
        [sys.executable, "-c", "import coopuq.paths as p; print(p.__file__);print(p.config_dir())"],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        check=True,
    ).stdout.split()
    assert where[0].startswith(str(target)) and where[1] == str(target / "coopuq" / "conf")
    r = run(["--cfg", "job"], cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert "num_pedestrians" in r.stdout


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["fusion=early", "fusion.aggregates=[max]"], "fusion=early supports aggregate in"),
        (["scale.predictor=huge"], "scale.predictor must be smoke, demo or paper"),
        (["job=dance"], "job must be predict or episodes"),
    ],
)
def test_bad_predict_job_values(tmp_path, overrides, needle):
    r = run(
        ["scale=smoke", *overrides, f"cache_dir={tmp_path}", f"hydra.run.dir={tmp_path / 'x'}"],
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr[-2000:]
    assert needle in r.stderr.strip().splitlines()[-1] and "Traceback" not in r.stderr
