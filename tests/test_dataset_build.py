"""`coopuq-dataset build/info/verify`: round trip, determinism, kill-and-resume, corruption."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from coopuq.data.build import BuildError, DatasetConfig, build_dataset, episode_seed
from coopuq.data.collect import CollectConfig
from coopuq.data.inspect import verify
from coopuq.data.shards import ShardReader
from coopuq.sim.scenarios import load_scenario

TINY = ["scale=smoke", "dataset.steps=30"]


def tiny_config(**kw):
    env = load_scenario("train", num_pedestrians=[10, 12], max_steps=10**9)
    base = dict(
        env=env,
        collect=CollectConfig(),
        episodes={"train": 3, "test": 1},
        steps=30,
        episodes_per_shard=1,
        seed=5,
    )
    return DatasetConfig(**{**base, **kw})


def cli(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "coopuq.data.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def shard_hashes(root):
    return {e["file"]: e["sha256"] for e in json.loads((root / "index.json").read_text())["shards"]}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "tiny"
    index = build_dataset(tiny_config(), out, workers=1, progress=False)
    return out, index


def test_round_trip_contents(built):
    out, index = built
    assert index["splits"] == {
        "train": {"episodes": 3, "samples": 3 * 3 * 21},
        "test": {"episodes": 1, "samples": 3 * 21},
    }
    reader = ShardReader(out / "train-00000.h5")
    ep = reader.episode(0)
    assert ep.scans.shape == (30, 3, 720) and ep.scans.dtype == np.float32
    assert ep.poses.shape == (30, 3, 3) and ep.world.human_legs.shape[0] == 30
    assert 10 <= ep.world.human_radius.shape[0] <= 12
    assert ep.scans.max() <= 7.0 and ep.scans.min() >= 0
    np.testing.assert_allclose(np.diff(ep.timestamps), 0.1)
    # the recorded scan is what the LiDAR kernel sees from the recorded pose and world
    from coopuq.sim.lidar import beam_angles, polygon_segments, raycast, rectangle_segments

    t = 17
    segs = np.concatenate(
        [rectangle_segments(ep.world.width, ep.world.height), polygon_segments(ep.world.obstacles)]
    )
    circles = np.concatenate([ep.world.human_legs[t].reshape(-1, 3), ep.robot_disks(t)])
    angles = ep.poses[t, :, 2:3] + beam_angles(720)[None]
    again = raycast(ep.poses[t, :, :2], angles, segs, circles, 7.0)
    np.testing.assert_allclose(again, ep.scans[t], atol=2e-3)  # legs stored as float32
    attrs = reader.attrs
    assert attrs["schema_version"] == 1 and attrs["split"] == "train" and attrs["seed"] == 5
    assert attrs["scenario"] == "train" and attrs["coopuq_version"] == "0.1.0"
    assert json.loads(attrs["config"])["steps"] == 30
    reader.close()
    assert verify(out) == []


def test_same_contents_whatever_the_number_of_workers(built, tmp_path):
    out, _ = built
    two = tmp_path / "two"
    build_dataset(tiny_config(), two, workers=2, progress=False)
    assert shard_hashes(two) == shard_hashes(out)


def test_different_seed_different_data(built, tmp_path):
    out, _ = built
    other = tmp_path / "other"
    build_dataset(tiny_config(seed=6), other, workers=1, progress=False)
    assert shard_hashes(other) != shard_hashes(out)
    assert episode_seed(5, "train", 0) != episode_seed(5, "test", 0)


@pytest.mark.slow  # 11 s: kills a real build
def test_kill_and_resume_gives_the_uninterrupted_dataset(tmp_path):
    out = tmp_path / "killed"
    args = [
        *TINY,
        "dataset.episodes.train=6",
        "dataset.episodes.test=0",
        "seed=9",
        "workers=1",
        f"out={out}",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "coopuq.data.cli", "build", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 300
    while time.time() < deadline and len(list(out.glob("train-*.h5"))) < 2:
        assert proc.poll() is None, "the build ended before it could be killed"
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = sorted(out.glob("train-*.h5"))
    assert 2 <= len(done) < 6 and not (out / "index.json").exists()
    for shard in done:  # every shard under its final name is whole
        with h5py.File(shard, "r") as f:
            assert len(f["episodes"]) == 1
    r = cli("build", *args)
    assert r.returncode == 0, r.stderr
    assert not list(out.glob(".*tmp*"))
    fresh = tmp_path / "fresh"
    r = cli("build", *[a if not a.startswith("out=") else f"out={fresh}" for a in args])
    assert r.returncode == 0, r.stderr
    assert shard_hashes(out) == shard_hashes(fresh)
    assert cli("verify", str(out)).returncode == 0


def test_rebuilding_a_complete_dataset_is_a_no_op(built):
    out, index = built
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("*.h5")}
    build_dataset(tiny_config(), out, workers=1, progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.h5")} == before


def test_another_config_into_the_same_directory_is_refused(built):
    out, _ = built
    with pytest.raises(BuildError, match="another config"):
        build_dataset(tiny_config(steps=31), out, workers=1, progress=False)


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir()
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def test_verify_names_the_corrupt_shard(built, tmp_path):
    out, _ = built
    bad = _copy(out, tmp_path / "bad")
    shard = bad / "train-00001.h5"
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    r = cli("verify", str(bad))
    assert r.returncode == 1
    assert "train-00001.h5: checksum mismatch" in r.stderr
    assert "train-00000.h5" not in r.stderr


def test_verify_finds_missing_extra_and_bad_values(built, tmp_path):
    out, _ = built
    bad = _copy(out, tmp_path / "bad2")
    (bad / "test-00000.h5").rename(bad / "stray.h5")
    problems = verify(bad)
    assert any("test-00000.h5: missing" in p for p in problems)
    assert any("stray.h5: shard not listed" in p for p in problems)
    # a shard whose values are out of range but whose checksum was updated
    bad3 = _copy(out, tmp_path / "bad3")
    with h5py.File(bad3 / "train-00002.h5", "r+") as f:
        f["episodes/00000/scans"][0, 0, 0] = 50.0
    index = json.loads((bad3 / "index.json").read_text())
    from coopuq.data.shards import file_sha256

    for e in index["shards"]:
        e["sha256"] = file_sha256(bad3 / e["file"])
    (bad3 / "index.json").write_text(json.dumps(index))
    problems = verify(bad3)
    assert problems == ["train-00002.h5: episode 00000: scans outside [0, 7.0] or not finite"]


def test_info_and_cli_errors(built, tmp_path):
    out, _ = built
    r = cli("info", str(out))
    assert r.returncode == 0
    assert "train" in r.stdout and "samples" in r.stdout and "B per window" in r.stdout
    r = cli("info", str(tmp_path / "nope"))
    assert r.returncode == 2 and r.stderr.startswith("coopuq-dataset: error:")
    assert "nope" in r.stderr
    r = cli("build", "scale=huge")
    assert r.returncode == 2 and "coopuq-dataset: error:" in r.stderr
    assert "Traceback" not in r.stderr
