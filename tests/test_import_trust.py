"""`coopuq-dataset import` refuses bad input in one line and never writes what verify rejects.

Issue 7: must fix 8 (NaN odometry, all-NaN scans, validating episodes before writing), must
fix 9 (`--out` a file, inside a file, a non-empty directory, a read-only place), the
SIGKILL temporaries and the LaserScan field messages. Recordings are made in the test.
"""

from __future__ import annotations

import dataclasses
import errno
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from coopuq.data import import_output
from coopuq.data.importer import ImportOptions
from coopuq.data.inspect import verify
from coopuq.data.recordings import read_scans
from coopuq.io import temporary_sibling
from tests.conftest import PROJECT_ROOT
from tests.import_helpers import assert_one_line_error, episodes, listing, run_import
from tests.recording_factory import BEAMS, recording, write


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return write(recording(30), tmp_path_factory.mktemp("rec") / "good.bag")


def _with_message(rec, k: int, **fields):
    rec.scans[k] = dataclasses.replace(rec.scans[k], **fields)
    return rec


# --- LaserScan fields ------------------------------------------------------------------------

BAD_FIELDS = [
    ({"angle_increment": math.nan}, "angle_increment is nan"),
    ({"angle_increment": 0.0}, "angle_increment is 0.0"),
    ({"angle_increment": math.inf}, "angle_increment is inf"),
    ({"angle_min": -math.inf}, "angle_min is -inf"),
    ({"angle_min": 100.0}, "angle_min is 100.0; it must be an angle within +-4 pi rad"),
    ({"range_max": math.nan}, "range_max is nan"),
    ({"range_min": math.nan}, "range_min is nan"),
    ({"range_min": math.inf, "range_max": math.inf}, "range_min is inf"),
    ({"range_min": 5.0, "range_max": 1.0}, "range_max 1 is below range_min 5"),
    ({"range_max": 0.0, "range_min": 0.0}, "range_max is 0.0"),
    ({"ranges": np.zeros(0, np.float32)}, "has no ranges"),
    ({"angle_increment": 0.1}, f"{BEAMS} beams at angle_increment 0.1 rad span"),
]


@pytest.mark.parametrize("every", [True, False], ids=["every-message", "message-5"])
@pytest.mark.parametrize(("fields", "needle"), BAD_FIELDS, ids=[n for _, n in BAD_FIELDS])
def test_impossible_laser_scan_fields_are_one_line_errors(tmp_path, capsys, fields, needle, every):
    rec = recording(30, **fields) if every else _with_message(recording(30), 4, **fields)
    path = write(rec, tmp_path / "bad.bag")
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--static")
    where = "message 1 of 30" if every else "message 5 of 30"
    assert_one_line_error(rc, err, "bad.bag", "/scan", where, needle)
    assert "change" not in err  # NaN range_max used to be reported as changing limits
    assert listing(tmp_path) == ["bad.bag"]


def test_limits_that_really_change_name_both(tmp_path, capsys) -> None:
    path = write(_with_message(recording(30), 7, range_max=20.0), tmp_path / "lim.bag")
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--static")
    assert_one_line_error(rc, err, "limits change", "message 8: range 0.05..20 m", "0.05..10 m")


def test_a_clockwise_sensor_is_read_counter_clockwise(tmp_path, capsys) -> None:
    inc = 2 * math.pi / BEAMS
    ccw = recording(30)
    cw = recording(30, angle_min=math.pi - inc, angle_increment=-inc)
    for s in cw.scans:
        s.ranges = s.ranges[::-1].copy()
    a = read_scans(write(ccw, tmp_path / "ccw.bag"))
    b = read_scans(write(cw, tmp_path / "cw.bag"))
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert b.angle_increment == a.angle_increment > 0
    assert b.angle_min == pytest.approx(a.angle_min, abs=1e-5)
    rc, _, err = run_import(capsys, tmp_path / "cw.bag", tmp_path / "out", "--static")
    assert rc == 0 and verify(tmp_path / "out") == [], err


def test_an_unbounded_range_max_is_accepted(tmp_path, capsys) -> None:
    path = write(recording(30, range_max=math.inf), tmp_path / "inf.bag")
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--static")
    assert rc == 0 and "error" not in err, err
    assert verify(tmp_path / "out") == []


def test_nan_inf_and_negative_readings_are_no_returns(tmp_path, capsys) -> None:
    rec = recording(30)
    for s in rec.scans:
        s.ranges[::3], s.ranges[1::3] = np.nan, -np.inf
        s.ranges[2::9] = -1.0
    rc, _, err = run_import(capsys, write(rec, tmp_path / "r.bag"), tmp_path / "out", "--static")
    assert rc == 0 and "warning" not in err, err
    (ep,) = episodes(tmp_path / "out")
    assert np.isfinite(ep.scans).all() and ep.scans.min() >= 0 and ep.scans.max() <= 7.0
    assert verify(tmp_path / "out") == []


def test_scans_without_any_valid_reading_import_with_a_count(tmp_path, capsys) -> None:
    rec = recording(30)
    for s in rec.scans[:21]:
        s.ranges[:] = np.nan
    rc, _, err = run_import(capsys, write(rec, tmp_path / "nan.bag"), tmp_path / "out", "--static")
    assert rc == 0, err
    assert "warning:" in err and "21 of 30 scans have no valid reading" in err
    (ep,) = episodes(tmp_path / "out")
    assert np.all(ep.scans[:21] == 7.0) and verify(tmp_path / "out") == []


# --- poses -----------------------------------------------------------------------------------


def test_odometry_poses_are_used(tmp_path, capsys) -> None:
    rec = recording(30, odometry=True)
    rc, _, err = run_import(
        capsys, write(rec, tmp_path / "o.bag"), tmp_path / "out", "--odom", "/odom"
    )
    assert rc == 0, err
    (ep,) = episodes(tmp_path / "out")
    np.testing.assert_allclose(ep.poses[:, 0, :2], [o[1:3] for o in rec.odometry], atol=1e-9)


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_nan_odometry_is_refused_naming_the_topic(tmp_path, capsys, value) -> None:
    rec = recording(30, odometry=True)
    rec.odometry[12] = (rec.odometry[12][0], value, 1.0, 0.0)
    path = write(rec, tmp_path / "o.bag")
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--odom", "/odom")
    assert_one_line_error(rc, err, "o.bag", "/odom: 1 of 30 odometry poses are NaN or infinite")
    assert listing(tmp_path) == ["o.bag"]


def test_ticks_without_odometry_nearby_are_left_out(tmp_path, capsys) -> None:
    rec = recording(40, odometry=True)
    rec.odometry = rec.odometry[:25]  # odometry stops 1.5 s before the scans do
    rc, _, err = run_import(
        capsys, write(rec, tmp_path / "o.bag"), tmp_path / "out", "--odom", "/odom"
    )
    assert rc == 0 and "5 of 40 ticks have no odometry /odom pose within max_gap 1 s" in err
    assert [ep.num_steps for ep in episodes(tmp_path / "out")] == [35]


def test_episodes_are_checked_with_verify_rules_before_writing(tmp_path, capsys, monkeypatch):
    # Should a pose source ever produce NaN, nothing that verify rejects is written.
    import coopuq.data.importer as importer

    monkeypatch.setattr(importer, "interpolate_poses", lambda s, p, q: np.full((len(q), 3), np.nan))
    rec = recording(30, odometry=True)
    rc, _, err = run_import(
        capsys, write(rec, tmp_path / "o.bag"), tmp_path / "out", "--odom", "/odom"
    )
    assert_one_line_error(
        rc, err, "refusing to write a dataset verify rejects", "poses contain NaN"
    )
    assert listing(tmp_path) == ["o.bag"]


# --- options ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "needle"),
    [
        ({"max_gap": math.nan}, "max_gap must be a finite number of seconds >= one tick"),
        ({"max_gap": math.inf}, "max_gap must be"),
        ({"max_gap": 0.05}, "(0.1 s at 10 Hz), got 0.05"),
        ({"split": "holdout"}, "split must be one of"),
        ({"rate_hz": 0.0}, "rate_hz must be a finite number > 0"),
        ({"num_beams": 0}, "num_beams must be an integer >= 1"),
        ({"past": 2.5}, "past must be an integer"),
        ({"tf": "map"}, "--tf must be PARENT:CHILD"),
        ({"odom": "/odom", "static": True}, "choose one pose source"),
    ],
)
def test_import_options_check_themselves(options, needle) -> None:
    with pytest.raises(ValueError, match=re.escape(needle)):
        ImportOptions(**options)


@pytest.mark.parametrize("value", ["nan", "-1", "0", "inf"])
def test_bad_max_gap_on_the_command_line(bag, tmp_path, capsys, value) -> None:
    rc, _, err = run_import(capsys, bag, tmp_path / "out", "--max-gap", value)
    assert_one_line_error(rc, err, "max_gap must be")
    assert listing(tmp_path) == []


# --- the output ------------------------------------------------------------------------------


def test_out_an_existing_file(bag, tmp_path, capsys) -> None:
    target = tmp_path / "notes.txt"
    target.write_text("mine")
    rc, _, err = run_import(capsys, bag, target)
    assert_one_line_error(rc, err, str(target), "exists and is not a directory")
    assert target.read_text() == "mine" and listing(tmp_path) == ["notes.txt"]


def test_out_inside_a_file(bag, tmp_path, capsys) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    rc, _, err = run_import(capsys, bag, tmp_path / "notes.txt" / "sub" / "out")
    assert_one_line_error(rc, err, "notes.txt is a file, not a directory")
    assert listing(tmp_path) == ["notes.txt"]


def test_out_a_non_empty_directory_is_left_alone(bag, tmp_path, capsys) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "keep.txt").write_text("mine")
    rc, _, err = run_import(capsys, bag, tmp_path / "data")
    assert_one_line_error(rc, err, "already exists and is not empty")
    assert listing(tmp_path) == ["data", "data/keep.txt"]


def test_out_an_empty_directory_is_filled(bag, tmp_path, capsys) -> None:
    (tmp_path / "data").mkdir()
    rc, _, err = run_import(capsys, bag, tmp_path / "data", "--static")
    assert rc == 0, err
    assert verify(tmp_path / "data") == [] and listing(tmp_path) == [
        "data",
        "data/index.json",
        "data/test-00000.h5",
    ]


def test_a_filesystem_that_refuses_the_write(bag, tmp_path, capsys, monkeypatch) -> None:
    def read_only(path, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    monkeypatch.setattr(import_output, "write_shard", read_only)
    out = tmp_path / "new" / "parents" / "out"
    rc, _, err = run_import(capsys, bag, out, "--static")
    assert_one_line_error(rc, err, str(out), "cannot write the dataset: Read-only file system")
    assert listing(tmp_path) == []  # no temporary, and the parents it made are gone again


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_parent(bag, tmp_path, capsys) -> None:
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        rc, _, err = run_import(capsys, bag, parent / "out", "--static")
    finally:
        parent.chmod(0o755)
    assert_one_line_error(rc, err, str(parent / "out"), "Permission denied")
    assert listing(tmp_path) == ["ro"]


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_temporaries_of_killed_imports_to_this_out_are_removed(bag, tmp_path, capsys) -> None:
    out = tmp_path / "data"
    dead, alive = _dead_pid(), os.getppid()
    stale = tmp_path / f".data.coopuq-tmp-import-{dead}-0badf00d"
    (stale / "sub").mkdir(parents=True)
    (stale / "sub" / "test-00000.h5").write_bytes(b"half")
    keep = [
        tmp_path / f".data.coopuq-tmp-import-{alive}-0000beef",  # a running import
        tmp_path / f".other.coopuq-tmp-import-{dead}-0badf00d",  # another --out
        tmp_path / f".data.coopuq-tmp-build-{dead}-0badf00d",  # another tool's
        tmp_path / ".data.tmp-123",  # not a marked temporary at all
        tmp_path / ".data.keep",
    ]
    for path in keep:
        path.write_text("not the import's to delete")
    rc, _, err = run_import(capsys, bag, out, "--static")
    assert rc == 0, err
    assert not stale.exists() and all(p.read_text().startswith("not") for p in keep)
    assert verify(out) == []


def test_an_import_killed_while_writing_is_cleaned_by_the_next(bag, tmp_path, capsys) -> None:
    out = tmp_path / "data"
    # The import stops (sleeps) after writing its shard into the temporary, and is killed.
    code = (
        "import sys, time\n"
        "import coopuq.data.import_output as o\n"
        "from coopuq.data.cli import main\n"
        "write = o.write_shard\n"
        "o.write_shard = lambda *a, **k: (write(*a, **k), time.sleep(120))\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    args = [sys.executable, "-c", code, "import", str(bag), "--out", str(out), "--static"]
    child = subprocess.Popen(args, env=env, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".data.coopuq-tmp-import-*/test-00000.h5")):
        assert child.poll() is None and time.monotonic() < deadline, child.stderr.read()
        time.sleep(0.05)
    child.send_signal(signal.SIGKILL)
    child.wait()
    (left,) = tmp_path.glob(".data.coopuq-tmp-import-*")
    assert not out.exists()
    rc, _, err = run_import(capsys, bag, out, "--static")
    assert rc == 0, err
    assert not left.exists() and listing(tmp_path) == [
        "data",
        "data/index.json",
        "data/test-00000.h5",
    ]


def test_the_temporary_is_marked_as_the_imports(tmp_path) -> None:
    # The name the cleanup looks for is the one coopuq.io gives the import's temporaries.
    tmp = temporary_sibling(tmp_path / "data", owner=import_output.OWNER)
    tmp.mkdir()
    assert import_output.stale_imports(tmp_path / "data") == []  # this process is alive
