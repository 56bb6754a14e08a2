"""`python -m coopuq.run` end to end, its errors, Ctrl-C, and the configs shipped inside the
wheel. (More bad values, in-process: tests/test_jobs_errors.py.)"""

import json
import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import pytest

from coopuq.jobs.registry import JOBS
from coopuq.report.__main__ import main as report_main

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
    assert "SR success" in r.stdout and "AA mean acceleration (m/s^2)" in r.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "test" and metrics["episodes"] == 1
    assert 0.0 <= metrics["SR"] <= 1.0
    rates = sum(metrics[k] for k in ("SR", "CR_obs", "CR_npc", "CR_robot", "TR"))
    assert rates == pytest.approx(1.0)  # every robot ends in exactly one way
    assert (out / "episode_000.gif").stat().st_size > 1000
    assert (out / ".hydra" / "config.yaml").is_file()


def test_summary_legend_explains_every_column():
    from coopuq.jobs.episodes import _format_summary

    keys = ["SR", "CR_obs", "CR_npc", "CR_robot", "TR", "NT", "PL", "AA", "AA_authors"]
    stats = {"episodes": 2, "robots": 6, **{k: 0.5 for k in keys}}
    counts, head, row, legend = _format_summary(stats).splitlines()
    assert counts == "2 episodes, 6 robots"
    assert head.replace("|", " ").split() == keys and row.split(" | ")[0].strip() == "0.500"
    explained = {k for k in keys if f"{k} " in legend}
    assert explained == set(keys), set(keys) - explained
    assert "(s)" in legend and "(m)" in legend and "(m/s^2)" in legend


@pytest.mark.slow  # 15 s: two episode jobs; same bytes are also tested per layer
def test_same_seed_same_metrics(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        r = run(
            ["job=episodes", "scale=smoke", "episodes.render.enabled=false", f"hydra.run.dir={d}"],
            cwd=tmp_path,
        )
        assert r.returncode == 0, r.stderr
    ma, mb = (json.loads((d / "metrics.json").read_text()) for d in (a, b))
    assert ma == mb


def test_bad_values_give_one_line_and_exit_2(tmp_path):
    r = run(
        [
            "job=episodes",
            "scale=smoke",
            "episodes.render.format=avi",
            f"hydra.run.dir={tmp_path / 'x'}",
        ],
        cwd=tmp_path,
    )
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert lines[-1].startswith("coopuq: error:")
    assert "render.format must be gif or mp4" in lines[-1]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "x" / "metrics.json").exists()


@pytest.mark.slow  # 10 s: builds a wheel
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
    assert "coopuq/conf/hydra/help/coopuq.yaml" in names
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
    r = run(["--help"], cwd=tmp_path, env=env)
    assert r.returncode == 0 and "Jobs (job=NAME):" in r.stdout, r.stdout + r.stderr


HELP_ENTRY_POINTS = {
    "python -m coopuq.run": [sys.executable, "-m", "coopuq.run"],
    # what the `coopuq` console script runs: coopuq.run:main
    "coopuq": [
        sys.executable,
        "-c",
        "import sys; sys.argv[0] = 'coopuq'; from coopuq.run import main; main()",
    ],
}


@pytest.mark.parametrize("entry", sorted(HELP_ENTRY_POINTS))
def test_help_lists_the_jobs_and_groups(tmp_path, entry):
    r = subprocess.run(
        [*HELP_ENTRY_POINTS[entry], "--help"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    jobs = r.stdout.split("Jobs (job=NAME):")[1].split("Main config groups")[0]
    listed = [ln.split()[0] for ln in jobs.splitlines() if ln.startswith("  ") and ln[2] != " "]
    assert listed == list(JOBS)  # every registered job, and only those
    groups = r.stdout.split("Main config groups (GROUP=OPTION):")[1].split("\n\n")[0]
    for group in ("scale", "fusion", "scenario", "experiment"):
        assert f"\n  {group} " in groups, group
    assert "fusion: early, late, middle, none" in r.stdout  # the options, from conf/ itself
    assert "== Config ==" not in r.stdout and "cache_dir: runs/cache" not in r.stdout
    assert not list(tmp_path.iterdir())  # --help runs nothing and writes nothing


# --- the prediction job end to end at smoke scale, with the smallest sizes ----------------


def tiny(steps: int = 2, progress: bool = False) -> list[str]:
    """Overrides for a prediction job with the smallest sizes (no cooperation)."""
    return [
        "job=predict",
        "scale=smoke",
        "fusion=none",
        "threads=1",
        "workers=1",
        f"train.progress={str(progress).lower()}",
        f"train.max_steps={steps}",
        f"train.val_every={steps}",
        "eval.windows=8",
        "eval.fps_windows=2",
        "eval.fps_repeats=1",
    ]


@pytest.fixture(scope="module")
def smoke_cache(tmp_path_factory):
    """One short prediction job (no cooperation): its cache and output directory."""
    base = tmp_path_factory.mktemp("e2e")
    out = base / "run"
    r = run([*tiny(), f"cache_dir={base / 'cache'}", f"hydra.run.dir={out}"], cwd=base)
    assert r.returncode == 0, r.stderr[-3000:]
    return base / "cache", out


def test_a_short_prediction_job_end_to_end(smoke_cache, capsys):
    cache, out = smoke_cache
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["fusion"] == "none" and metrics["train"]["steps"] == 2
    rows = {(r["cooperation"], r["aggregate"]): r for r in metrics["rows"]}
    assert set(rows) == {("none", "none"), ("persistence", "none")}
    assert metrics["labels"] == "fused_scans"  # the paper's labels, true occupancy beside
    for row in rows.values():
        assert len(row["conditions"]["no_delay"]["ssim"]["mean"]) == 5
        assert len(row["oracle"]["ssim_authors"]["mean"]) == 5
    ckpt = Path(metrics["checkpoint"])
    assert ckpt.name == "model.pt" and ckpt.with_suffix(".json").is_file()
    for entry in (ckpt.parent, Path(metrics["dataset"])):
        done = json.loads((entry / "DONE.json").read_text())
        assert entry.parent == cache and done["files"]
    assert report_main([str(out), "--no-figure"]) == 0
    table = (out / "table1.md").read_text()
    cells = [[c.strip() for c in line.split("|")[1:4]] for line in table.splitlines()]
    assert ["SOGMP++", "No cooperation", "1"] in cells  # the columns are padded to line up
    assert ["Persistence", "Last own grid held", "1"] in cells
    assert "Scored on true occupancy (oracle labels)" in table


def _read_into(stream, sink: list[str]) -> None:
    for chunk in iter(lambda: stream.read(1), ""):
        sink.append(chunk)


@pytest.mark.slow  # 12 s; the in-process interrupt tests stay in the default suite
def test_ctrl_c_during_training_exits_130_and_keeps_nothing(smoke_cache, tmp_path):
    """A real SIGINT while Lightning trains: one line, exit 130, no checkpoint, no DONE.json
    for the predictor (the dataset, finished before, stays cached)."""
    cache, _ = smoke_cache
    args = [
        *tiny(steps=100_000, progress=True),  # the bar says when training has started
        f"cache_dir={cache}",
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "coopuq.run", *args],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        # a shell that started these tests in the background may have SIGINT ignored, and
        # children inherit that; Ctrl-C in a terminal is delivered with its default action
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    out, err = [], []
    readers = [
        threading.Thread(target=_read_into, args=(proc.stdout, out), daemon=True),
        threading.Thread(target=_read_into, args=(proc.stderr, err), daemon=True),
    ]
    for t in readers:
        t.start()
    try:
        deadline = time.monotonic() + 300
        while "Epoch 0" not in "".join(out) + "".join(err):
            assert proc.poll() is None, "".join(err)[-3000:]
            assert time.monotonic() < deadline, "training did not start"
            time.sleep(0.2)
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    for t in readers:
        t.join(timeout=10)
    stderr = "".join(err)
    assert code == 130, stderr[-3000:]
    lines = [ln for ln in stderr.replace("\r", "\n").splitlines() if ln.strip()]
    assert lines[-1] == "coopuq: interrupted" and "Traceback" not in stderr
    predictors = [d for d in cache.glob("predictor-*") if d.is_dir()]
    interrupted = [d for d in predictors if not (d / "DONE.json").exists()]
    assert len(predictors) == 2 and len(interrupted) == 1
    assert not (interrupted[0] / "model.pt").exists()
    assert not (tmp_path / "run" / "metrics.json").exists()
    assert all((d / "DONE.json").exists() for d in cache.glob("dataset-*") if d.is_dir())


# --- Table I on a real recording: a trained predictor scored on an imported robot's scans ---


@pytest.mark.slow  # ~35 s: it evaluates twice; the default suite stays under 5 minutes
def test_a_trained_predictor_is_scored_on_an_imported_recording(smoke_cache, tmp_path):
    from coopuq.data.importer import import_recording
    from tests.conftest import REAL_FIXTURES

    bag = REAL_FIXTURES / "hokuyo_indoor_ros2.mcap"
    if not bag.is_file():
        pytest.skip(f"real fixtures not found at {REAL_FIXTURES}")
    recording = tmp_path / "robot"
    import_recording(bag, recording)
    cache, smoke_out = smoke_cache
    out = tmp_path / "run"
    args = [*tiny(), f"cache_dir={cache}", f"hydra.run.dir={out}", f"eval.dataset={recording}"]
    r = run(args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    trained = json.loads((smoke_out / "metrics.json").read_text())["checkpoint"]
    assert metrics["checkpoint"] == trained  # the cached predictor, trained on simulation
    assert metrics["evaluated_on"] == str(recording) and metrics["labels"] == "fused_scans"
    rows = {(row["cooperation"], row["aggregate"]): row for row in metrics["rows"]}
    assert set(rows) == {("none", "none"), ("persistence", "none")}
    for row in rows.values():
        assert "oracle" not in row  # a recording has no true occupancy
        ssim = row["conditions"]["no_delay"]["ssim_authors"]["mean"]
        assert len(ssim) == 5 and all(0.0 <= v <= 1.0 for v in ssim)
    # persistence on the robot's own scans: a static indoor scene changes little in 0.1 s
    assert rows[("persistence", "none")]["conditions"]["no_delay"]["iou_authors"]["mean"][0] > 0.3
    # the oracle cannot be asked of a recording: one line, exit 2, nothing written
    r = run([*args, "eval.labels=oracle", f"hydra.run.dir={tmp_path / 'no'}"], cwd=tmp_path)
    assert r.returncode == 2 and "has no true occupancy" in r.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "no" / "metrics.json").exists()
