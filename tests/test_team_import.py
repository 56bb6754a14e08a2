"""Several robots in one imported dataset: our own exports, and the Hokuyo fixture as two robots."""

from __future__ import annotations

import numpy as np
import pytest
from mcap.writer import Writer

from coopuq.data.cli import main
from coopuq.data.export_mcap import export_episode_mcap
from coopuq.data.inspect import verify
from coopuq.data.schema import BeamLayout, EpisodeData
from coopuq.data.shards import ShardReader
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.sim.lidar import beam_angles
from tests.conftest import REAL_FIXTURES
from tests.dataset_fixtures import error_line, run_main, shared_tiny
from tests.import_helpers import listing
from tests.team_recordings import (
    OFFSET,
    moved,
    one_mcap_per_robot,
    trajectory,
    two_robots_one_mcap,
)

needs_fixtures = pytest.mark.skipif(
    not REAL_FIXTURES.is_dir(), reason=f"real fixtures not found at {REAL_FIXTURES}"
)


def _read(root, split="test"):
    reader = ShardReader(root / f"{split}-00000.h5")
    try:
        return [reader.episode(k) for k in reader.episode_keys()], reader.layout
    finally:
        reader.close()


def test_an_exported_episode_comes_back_whole_as_a_three_robot_dataset(tmp_path_factory):
    tiny = shared_tiny(tmp_path_factory)
    tmp = tmp_path_factory.mktemp("roundtrip")
    assert run_main("export", tiny, "--episode", "0", "--out", tmp / "ep.mcap")[0] == 0
    rc, out, err = run_main("import", tmp / "ep.mcap", "--out", tmp / "back", "--frame", "world")
    assert rc == 0, err
    assert verify(tmp / "back") == []
    (orig,), layout = _read(tiny)
    (back,), back_layout = _read(tmp / "back")
    assert back.num_robots == orig.num_robots == 3
    np.testing.assert_array_equal(back.active, orig.active)
    np.testing.assert_array_equal(back.scans, orig.scans)
    np.testing.assert_allclose(back.poses, orig.poses, atol=1e-9)
    np.testing.assert_allclose(back.timestamps, orig.timestamps, atol=1e-9)
    np.testing.assert_allclose(back_layout.angles, layout.angles, atol=1e-12)
    # early fusion's windows (neighbours included) are those of the simulated episode
    cfg = WindowConfig(fusion="early")
    ours, theirs = WindowDataset(tmp / "back", "test", cfg), WindowDataset(tiny, "test", cfg)
    assert len(ours) == len(theirs) > 0
    for k in range(len(ours)):
        for key in ("past", "future", "poses"):
            np.testing.assert_allclose(ours[k][key].numpy(), theirs[k][key].numpy(), atol=1e-6)


def test_a_robot_that_leaves_is_inactive_after_the_round_trip(tmp_path):
    t_len, n = 14, 2
    rng = np.random.default_rng(3)
    layout = BeamLayout(beam_angles(720), 7.0)
    scans = rng.uniform(0.3, 6.9, (t_len, n, 720)).astype(np.float32)
    scans[:, :, ::7] = 7.0  # no return
    steps = np.arange(t_len)
    poses = np.zeros((t_len, n, 3))
    poses[:, 0] = np.column_stack([0.1 * steps, np.zeros(t_len), 0.05 * steps])
    poses[:, 1] = np.column_stack([3.0 - 0.1 * steps, np.ones(t_len), np.pi - 0.1 * steps])
    active = np.ones((t_len, n), bool)
    active[11:, 1] = False  # robot 1 leaves after step 10
    ep = EpisodeData(
        scans, poses, np.zeros((t_len, n, 2), np.float32), active, steps * 0.1, events=[None] * n
    )
    export_episode_mcap(ep, layout, tmp_path / "ep.mcap")
    rc, _, err = run_main(
        "import", tmp_path / "ep.mcap", "--out", tmp_path / "d", "--frame", "world"
    )
    assert rc == 0, err
    ((back,), _) = _read(tmp_path / "d")
    np.testing.assert_array_equal(back.active, active)
    np.testing.assert_array_equal(back.scans[active], scans[active])
    assert np.all(back.scans[~active] == 7.0)
    np.testing.assert_allclose(back.poses[active][:, :2], poses[active][:, :2], atol=1e-9)
    turn = np.angle(np.exp(1j * (back.poses[active][:, 2] - poses[active][:, 2])))
    np.testing.assert_allclose(turn, 0.0, atol=1e-9)


def test_an_mcap_of_another_encoding_is_refused_saying_what_import_reads(tmp_path):
    path = tmp_path / "odd.mcap"
    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="test")
        schema = w.register_schema("Thing", "jsonschema", b"{}")
        channel = w.register_channel("/scan", "json", schema)
        w.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    rc, _, err = run_main("import", path, "--out", tmp_path / "d")
    line = error_line(err)
    assert "message encodings json" in line and "foxglove.LaserScan" in line
    assert not (tmp_path / "d").exists()


def test_a_foxglove_mcap_without_scans_is_refused_in_one_line(tmp_path_factory):
    tiny = shared_tiny(tmp_path_factory)
    tmp = tmp_path_factory.mktemp("noscan")
    assert run_main("export", tiny, "--episode", "0", "--out", tmp / "ep.mcap")[0] == 0
    rc, _, err = run_main("import", tmp / "ep.mcap", "--out", tmp / "d", "--topic", "/tf")
    assert "'/tf' is foxglove.FrameTransforms, not sensor_msgs/msg/LaserScan" in error_line(err)
    rc, _, err = run_main("import", tmp / "ep.mcap", "--out", tmp / "d", "--frame", "nowhere")
    assert "no TF frame 'nowhere'" in error_line(err)
    assert listing(tmp) == ["ep.mcap"]


def test_export_writes_under_runs_by_default(tmp_path_factory, monkeypatch):
    tiny = shared_tiny(tmp_path_factory)
    cwd = tmp_path_factory.mktemp("cwd")
    monkeypatch.chdir(cwd)
    rc, out, err = run_main("export", tiny, "--episode", "0")
    assert rc == 0, err
    assert listing(cwd) == ["runs", "runs/export", "runs/export/tiny-auto-00000.mcap"]


@needs_fixtures
def test_the_hokuyo_as_two_robots_with_tf_to_a_shared_map(tmp_path):
    shift = 15  # ticks: robot 1 starts 1.5 s after robot 0
    rec = two_robots_one_mcap(tmp_path / "team.mcap", 40, shift * 10**8)
    rc, _, err = run_main("import", rec, "--out", tmp_path / "d", "--frame", "map")
    assert rc == 0, err
    ((ep,), _) = _read(tmp_path / "d")
    assert ep.num_robots == 2
    t_len = ep.num_steps
    on0, on1 = ep.active[:, 0], ep.active[:, 1]
    assert on0[:shift].all() and not on1[:shift].any()  # robot 1 has not started yet
    assert on1[-shift:].all() and not on0[-shift:].any()  # robot 0's recording has ended
    both = np.flatnonzero(on0 & on1)
    assert both.size == t_len - 2 * shift > 0
    # the same scans, 1.5 s apart on the shared clock
    k = np.flatnonzero(on0)
    k = k[k + shift < t_len]
    np.testing.assert_array_equal(ep.scans[k + shift, 1], ep.scans[k, 0])
    # poses: the TF written along trajectory(), robot 1 moved by OFFSET
    seconds = ep.timestamps[k]
    np.testing.assert_allclose(ep.poses[k, 0, :2], trajectory(seconds)[:, :2], atol=2e-3)
    np.testing.assert_allclose(ep.poses[k + shift, 1], moved(ep.poses[k, 0]), atol=1e-6)
    # robot 0's scans are what a single-robot import of its recording picks
    single = one_mcap_per_robot(tmp_path, 40, shift * 10**8)[0]
    assert run_main("import", single, "--out", tmp_path / "one", "--static")[0] == 0
    ((one,), _) = _read(tmp_path / "one")
    np.testing.assert_array_equal(ep.scans[on0, 0], one.scans[:, 0])


@needs_fixtures
def test_one_recording_per_robot_with_initial_poses_and_scan_matching(tmp_path):
    shift = 12
    recs = one_mcap_per_robot(tmp_path, 30, shift * 10**8)
    pose1 = ",".join(f"{v:.12g}" for v in OFFSET)
    args = ["--initial-pose", "0,0,0", "--initial-pose", pose1]
    rc, _, err = run_main("import", *recs, "--out", tmp_path / "d", *args)
    assert rc == 0, err
    ((ep,), _) = _read(tmp_path / "d")
    k = np.flatnonzero(ep.active[:, 0])
    k = k[k + shift < ep.num_steps]
    assert np.all(ep.active[k + shift, 1])
    np.testing.assert_allclose(ep.poses[k, 0][0], 0.0, atol=1e-12)  # starts at its initial pose
    np.testing.assert_allclose(ep.poses[k + shift, 1], moved(ep.poses[k, 0]), atol=1e-6)
    # robot 0's track is what scan matching gives in a single-robot import of its recording
    assert run_main("import", recs[0], "--out", tmp_path / "one")[0] == 0
    ((one,), _) = _read(tmp_path / "one")
    np.testing.assert_allclose(ep.poses[ep.active[:, 0], 0], one.poses[:, 0], atol=1e-9)


@needs_fixtures
@pytest.mark.parametrize(
    "args, needle",
    [
        ([], "2 robots need poses in a shared frame"),
        (["--initial-pose", "0,0,0"], "1 --initial-pose for 2 robots"),
        (["--initial-pose", "0,0", "--initial-pose", "1,1,1"], "expected X,Y,THETA"),
        (["--frame", "map", "--static"], "not allowed with argument"),
    ],
)
def test_team_options_that_cannot_work_are_refused(tmp_path, args, needle, capsys):
    recs = one_mcap_per_robot(tmp_path, 12, 10**8)
    try:
        rc = main(["import", *map(str, recs), "--out", str(tmp_path / "d"), *args])
    except SystemExit as exit_:  # argparse's own refusals
        rc = exit_.code
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and "Traceback" not in err
    assert not (tmp_path / "d").exists()


@pytest.mark.slow  # ~30 s: trains a smoke early-fusion predictor, then scores it
@needs_fixtures
def test_early_and_late_fusion_rows_on_the_hokuyo_team(tmp_path):
    import json
    import subprocess
    import sys

    rec = two_robots_one_mcap(tmp_path / "team.mcap", 120, 20 * 10**8)
    assert run_main("import", rec, "--out", tmp_path / "d", "--frame", "map")[0] == 0
    for mode in ("early", "late"):
        out = tmp_path / mode
        args = ["job=predict", "scale=smoke", f"fusion={mode}", "threads=1", "workers=1"]
        args += ["train.max_steps=2", "train.val_every=2", "train.progress=false"]
        args += [f"cache_dir={tmp_path / 'cache'}", f"hydra.run.dir={out}"]
        args += [f"eval.dataset={tmp_path / 'd'}", "eval.windows=8", "eval.fps_windows=2"]
        r = subprocess.run(
            [sys.executable, "-m", "coopuq.run", *args],
            capture_output=True,
            text=True,
            timeout=600,
            cwd=tmp_path,
        )
        assert r.returncode == 0, r.stderr[-3000:]
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["evaluated_on"] == str(tmp_path / "d")
        rows = {row["cooperation"] for row in metrics["rows"]}
        assert {mode, "persistence"} <= rows
