"""The artifact cache reuses an entry only after its checksums (and its own check) pass; a
damaged entry is rebuilt with a one-line message instead of failing every later run."""

import gc
import json
import threading
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from coopuq.data.build import DatasetConfig
from coopuq.data.collect import CollectConfig
from coopuq.data.inspect import verify
from coopuq.io import file_sha256
from coopuq.jobs.config import RunConfig
from coopuq.jobs.predict import FusionConfig, prepare
from coopuq.lit.evaluate import EvalConfig
from coopuq.lit.train import TrainConfig
from coopuq.models.checkpoint import load_predictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.pipeline.artifacts import DONE, ArtifactError, ArtifactStore, artifact_files
from coopuq.sim.scenarios import load_scenario


class Builder:
    """A build that writes two files (and a hidden temporary) and counts its calls."""

    def __init__(self, content: bytes = b"weights"):
        self.calls, self.seen, self.content = 0, [], content

    def __call__(self, d: Path) -> None:
        self.calls += 1
        self.seen.append(sorted(p.name for p in d.iterdir()))
        (d / "sub").mkdir(exist_ok=True)
        (d / "sub" / "a.bin").write_bytes(self.content)
        (d / "b.txt").write_text("notes")
        (d / ".lock-or-temp").write_text("not part of the artifact")


def _stderr_line(capsys) -> str:
    """The one cache message on stderr (progress bars aside)."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("cache:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_done_records_the_checksum_of_every_file(tmp_path):
    store, build = ArtifactStore(tmp_path), Builder()
    path = store.get_or_build("k", {"a": 1}, build)
    done = json.loads((path / DONE).read_text())
    assert done["files"] == {
        "b.txt": file_sha256(path / "b.txt"),
        "sub/a.bin": file_sha256(path / "sub" / "a.bin"),
    }
    assert done["config"] == {"a": 1} and done["key"] == "k"
    assert artifact_files(path) == done["files"]
    store.get_or_build("k", {"a": 1}, build)
    assert build.calls == 1


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda p: p.write_bytes(b"weighTs"), "sub/a.bin changed since it was built"),
        (lambda p: p.write_bytes(p.read_bytes()[:3]), "sub/a.bin changed since it was built"),
        (lambda p: p.unlink(), "sub/a.bin missing"),
    ],
    ids=["changed-byte", "truncated", "deleted"],
)
def test_a_damaged_entry_is_rebuilt_with_a_message(tmp_path, capsys, damage, reason):
    store, build = ArtifactStore(tmp_path), Builder()
    path = store.get_or_build("k", {}, build)
    (path / "stray").write_text("left by someone")
    damage(path / "sub" / "a.bin")
    capsys.readouterr()
    assert store.get_or_build("k", {}, build) == path
    assert _stderr_line(capsys) == f"cache: k is damaged ({reason}); rebuilding"
    assert build.calls == 2 and build.seen[1] == []  # not resumable: a fresh directory
    assert (path / "sub" / "a.bin").read_bytes() == b"weights"
    store.get_or_build("k", {}, build)
    assert build.calls == 2 and capsys.readouterr().err == ""


def test_a_resumable_entry_loses_only_its_damaged_files(tmp_path, capsys):
    store, build = ArtifactStore(tmp_path), Builder()
    path = store.get_or_build("k", {}, build, resumable=True)
    (path / "sub" / "a.bin").write_bytes(b"garbage")
    store.get_or_build("k", {}, build, resumable=True)
    assert "cache: k is damaged (sub/a.bin changed" in _stderr_line(capsys)
    assert build.seen[1] == [".lock-or-temp", "b.txt", "sub"]
    assert (path / "sub" / "a.bin").read_bytes() == b"weights"


@pytest.mark.parametrize(
    "done, reason",
    [
        ("{broken", "DONE.json unreadable"),
        ('{"key": "k", "config": {}}', "DONE.json records no checksums"),
        ('{"files": {"../outside.txt": "00"}}', "DONE.json names a file outside the entry"),
    ],
)
def test_an_untrustworthy_done_marker_rebuilds_the_entry(tmp_path, capsys, done, reason):
    store, build = ArtifactStore(tmp_path / "cache"), Builder()
    path = store.get_or_build("k", {}, build, resumable=True)
    outside = tmp_path / "cache" / "outside.txt"
    outside.write_text("not the cache's")
    (path / DONE).write_text(done)
    store.get_or_build("k", {}, build, resumable=True)
    line = _stderr_line(capsys)
    assert line.startswith(f"cache: k is damaged ({reason}") and line.endswith("; rebuilding")
    assert build.calls == 2 and build.seen[1] == []  # nothing to trust: the whole entry
    assert outside.read_text() == "not the cache's"
    assert json.loads((path / DONE).read_text())["files"]


def test_the_check_decides_too_and_names_the_files_to_rebuild(tmp_path, capsys):
    store, build = ArtifactStore(tmp_path), Builder()
    verdict = {"problems": []}

    def check(d: Path) -> list[str]:
        return verdict["problems"]

    def repair(d: Path) -> None:
        build(d)
        verdict["problems"] = []

    path = store.get_or_build("k", {}, build, check=check, resumable=True)
    verdict["problems"] = ["b.txt: scan 3 has NaN ranges"]
    store.get_or_build("k", {}, repair, check=check, resumable=True)
    assert _stderr_line(capsys) == "cache: k is damaged (b.txt: scan 3 has NaN ranges); rebuilding"
    assert build.seen[1] == [".lock-or-temp", "sub"]  # only b.txt was removed
    assert (path / DONE).is_file()


def test_an_artifact_that_fails_its_check_when_built_is_not_marked_done(tmp_path):
    store, build = ArtifactStore(tmp_path), Builder()
    with pytest.raises(ArtifactError, match=r"cache: k: .*fails its check \(bad \(\+1 more\)\)"):
        store.get_or_build("k", {}, build, check=lambda d: ["bad", "worse"])
    assert not store.is_done("k")
    store.get_or_build("k", {}, build, check=lambda d: [])
    assert store.is_done("k") and build.calls == 2


def test_concurrent_runs_on_a_damaged_entry_rebuild_it_once(tmp_path, capsys):
    store, build = ArtifactStore(tmp_path), Builder()
    path = store.get_or_build("k", {}, build)
    (path / "b.txt").write_text("changed")
    threads = [threading.Thread(target=store.get_or_build, args=("k", {}, build)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert build.calls == 2 and _stderr_line(capsys).startswith("cache: k is damaged (b.txt")


# --- the real pipeline: a cached dataset and a cached checkpoint -------------------------


@pytest.fixture
def tiny_job(tmp_path):
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the job's `threads`; tiny models train faster on one
    yield _tiny_job(tmp_path)
    torch.set_num_threads(threads)


def _tiny_job(tmp_path: Path) -> RunConfig:
    env = load_scenario("train", num_pedestrians=[5, 5], max_steps=10**9)
    dataset = DatasetConfig(
        env=env,
        collect=CollectConfig(),
        episodes={"train": 2, "val": 1, "test": 1},
        steps=20,
        episodes_per_shard=1,
        seed=3,
    )
    train = TrainConfig(
        max_steps=1,
        batch_size=4,
        val_every=1,
        val_windows=4,
        logger="none",
        progress=False,
        accelerator="cpu",
    )
    return RunConfig(
        dataset=dataset,
        predictor=PredictorConfig.smoke(),
        fusion=FusionConfig(mode="none"),
        train=train,
        eval=EvalConfig(windows=4),
        workers=1,
        threads=1,
        cache_dir=str(tmp_path / "cache"),
        out_dir=str(tmp_path / "out"),
    )


def _write_nan_scan(shard: Path) -> None:
    gc.collect()  # the last run's datasets keep their shards open for reading
    with h5py.File(shard, "r+") as f:
        (key,) = list(f["episodes"])
        scans = f["episodes"][key]["scans"]
        scans[3, 0, 7] = np.nan


def _record_done_again(ds_dir: Path) -> None:
    """What an older coopuq would have done: bless the entry's current bytes."""
    done = json.loads((ds_dir / DONE).read_text())
    done["files"] = artifact_files(ds_dir)
    (ds_dir / DONE).write_text(json.dumps(done))


def test_pipeline_rebuilds_a_damaged_dataset_and_checkpoint(tiny_job, capsys):
    ds_dir, ckpt, ds_key = prepare(tiny_job)
    shard = ds_dir / "train-00001.h5"
    original = shard.read_bytes()
    weights = ckpt.read_bytes()
    capsys.readouterr()

    # a NaN written into a scan of a cached shard: that shard is rebuilt, not trained on
    _write_nan_scan(shard)
    assert prepare(tiny_job)[1] == ckpt
    line = _stderr_line(capsys)
    assert line.startswith(f"cache: {ds_key} is damaged (train-00001.h5 changed")
    assert line.endswith("; rebuilding")
    assert shard.read_bytes() == original and verify(ds_dir) == []

    # the same damage in an entry whose DONE.json blessed it: verify catches it
    _write_nan_scan(shard)
    _record_done_again(ds_dir)
    prepare(tiny_job)
    line = _stderr_line(capsys)
    assert line.startswith(f"cache: {ds_key} is damaged (train-00001.h5: ") and "rebuilding" in line
    assert shard.read_bytes() == original and verify(ds_dir) == []

    # a truncated checkpoint: retrained (same seed, same weights), then it loads
    ckpt.write_bytes(weights[: len(weights) // 3])
    assert prepare(tiny_job)[1] == ckpt
    line = _stderr_line(capsys)
    assert (
        line.startswith("cache: predictor-none-") and "model.pt changed since it was built" in line
    )
    assert ckpt.read_bytes() == weights
    load_predictor(ckpt, tiny_job.predictor, "none")
    prepare(tiny_job)
    assert "cache:" not in capsys.readouterr().err
