"""Issue 19 §5, a full disk: `out=`, `--out` or `cache_dir` on a filesystem with no space
left is one line naming the file, exit status 2, and no temporary left behind (HDF5 used to
crash the process with SIGSEGV, and import left its temporary directory).

The commands run in a child process with a tiny tmpfs mounted in its own mount namespace
(tests/full_disk.py); they skip where the machine does not allow that.
"""

from __future__ import annotations

import errno

import pytest
from omegaconf import OmegaConf

from coopuq.io import TMP_TAG, atomic_write, os_error_line
from coopuq.run import _os_error_line
from tests import full_disk
from tests.dataset_fixtures import TINY
from tests.recording_factory import recording, write

needs_tmpfs = pytest.mark.skipif(
    not full_disk.available(), reason="no user namespace or tmpfs mount allowed here"
)
FULL = "No space left on device"


def _one_error_line(outcome: full_disk.Outcome, prefix: str) -> str:
    lines = [ln for ln in outcome.stderr.splitlines() if ln.strip() and "it/s]" not in ln]
    errors = [ln for ln in lines if ln.startswith(prefix)]
    assert outcome.returncode == 2, outcome.stderr
    assert "Traceback" not in outcome.stderr and len(errors) == 1, outcome.stderr
    return errors[0]


def test_a_write_that_fails_unnamed_names_its_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "metrics.json"
    with pytest.raises(OSError) as info, atomic_write(target) as tmp:
        tmp.write_text("{")
        raise OSError(errno.ENOSPC, FULL)  # what a write() on a full disk raises: no filename
    assert os_error_line(info.value) == f"{target}: {FULL}"
    assert list(tmp_path.iterdir()) == []


def test_a_library_write_that_names_no_file_names_the_run_s_directories():
    cfg = OmegaConf.create({"cache_dir": "runs/cache", "out_dir": "runs/out/x"})
    line = _os_error_line(OSError(errno.ENOSPC, FULL), cfg)
    assert line == f"{FULL} while writing under cache_dir=runs/cache or out_dir=runs/out/x"


@needs_tmpfs
@pytest.mark.parametrize("size", ["4k", "40k", "120k"])  # nothing fits; the shard; the index
def test_import_onto_a_full_disk_is_one_line_and_leaves_nothing(tmp_path, size):
    rec = write(recording(200), tmp_path / "scan.bag")
    mount = tmp_path / "full"
    outcome = full_disk.run_full(
        mount,
        size,
        ["-m", "coopuq.data.cli", "import", str(rec), "--out", str(mount / "out"), "--static"],
    )
    line = _one_error_line(outcome, "coopuq-dataset: error:")
    assert f"{mount / 'out'}: cannot write the dataset: {FULL} (writing " in line
    assert outcome.left == []  # no output directory, no temporary directory


@needs_tmpfs
@pytest.mark.slow  # a child process simulates two episodes (~10 s)
def test_a_build_onto_a_full_disk_is_one_line_and_keeps_only_what_resumes(tmp_path):
    mount = tmp_path / "full"
    out = mount / "ds"
    outcome = full_disk.run_full(
        mount, "8k", ["-m", "coopuq.data.cli", "build", *TINY, f"out={out}"]
    )
    line = _one_error_line(outcome, "coopuq-dataset: error:")
    assert line == f"coopuq-dataset: error: {out / 'train-00000.h5'}: {FULL}", line
    assert not [p for p in outcome.left if TMP_TAG in p]
    assert sorted(outcome.left) == ["ds", "ds/.coopuq.lock", "ds/build.json"]  # resumable


@needs_tmpfs
@pytest.mark.slow  # a child process composes the config and starts the job (~10 s each)
@pytest.mark.parametrize(
    "size, where, needle",
    [
        (
            "8k",
            "hydra.run.dir",
            "hydra.run.dir (or hydra.sweep.dir): cannot create or write {m}/run",
        ),
        ("100k", "hydra.run.dir", "{m}/run/episode_000.gif: " + FULL),
        ("8k", "cache_dir", "{m}/cache/dataset-"),
    ],
)
def test_a_run_onto_a_full_disk_is_one_line_naming_the_path(tmp_path, size, where, needle):
    mount = tmp_path / "full"
    job = "job=episodes" if where == "hydra.run.dir" else "job=predict"
    dirs = (
        [f"hydra.run.dir={mount / 'run'}", f"cache_dir={tmp_path / 'cache'}"]
        if where == "hydra.run.dir"
        else [f"hydra.run.dir={tmp_path / 'run'}", f"cache_dir={mount / 'cache'}"]
    )
    outcome = full_disk.run_full(mount, size, ["-m", "coopuq.run", job, "scale=smoke", *dirs])
    line = _one_error_line(outcome, "coopuq: error:")
    assert needle.format(m=mount) in line and FULL in line, line
    assert not [p for p in outcome.left if TMP_TAG in p]
