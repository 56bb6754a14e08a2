"""`coopuq-dataset import` on the real fixtures, good and bad."""

import subprocess
import sys

import numpy as np
import pytest

from coopuq.data.importer import ImportOptions, import_recording
from coopuq.data.inspect import verify
from coopuq.data.shards import ShardReader
from coopuq.data.windows import WindowConfig, WindowDataset
from tests.conftest import REAL_FIXTURES

FIXTURES = REAL_FIXTURES
pytestmark = pytest.mark.skipif(
    not FIXTURES.is_dir(), reason=f"real fixtures not found at {FIXTURES}"
)


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "coopuq.data.cli", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


def episode(root):
    reader = ShardReader(root / "test-00000.h5")
    try:
        return reader.episode(0), reader.layout, reader.attrs
    finally:
        reader.close()


@pytest.fixture(scope="module")
def hokuyo(tmp_path_factory):
    out = tmp_path_factory.mktemp("imp") / "hokuyo"
    import_recording(FIXTURES / "hokuyo_indoor_ros1.bag", out)
    return out


def test_ros1_bag_becomes_a_verified_scan_labelled_dataset(hokuyo):
    assert verify(hokuyo) == []
    ep, layout, attrs = episode(hokuyo)
    assert attrs["labels"] == "scans" and attrs["source"] == "real"
    assert layout.num_beams == 720 and layout.max_range == 7.0
    assert ep.scans.shape[1:] == (1, 720) and 350 <= ep.scans.shape[0] <= 360  # 35.8 s, 10 Hz
    np.testing.assert_allclose(np.diff(ep.timestamps), 0.1, atol=1e-6)
    # the Hokuyo covers ±2.086 rad: the 720-beam layout's rear beams are outside its view
    rear = np.abs(layout.angles) > 2.1
    assert np.all(ep.scans[:, 0, rear] == 7.0)
    assert np.mean(ep.scans[:, 0, ~rear] < 7.0) > 0.5
    step = np.hypot(*np.diff(ep.poses[:, 0, :2], axis=0).T)
    assert step.max() < 0.3 and np.sum(step) > 1.0  # scan matching: smooth, and it moved


def test_windows_over_a_real_recording_use_future_scans(hokuyo):
    ds = WindowDataset(hokuyo, "test", WindowConfig(fusion="none"))
    item = ds[100]
    assert item["past"].shape == (5, 64, 64) and item["future"].sum() > 0
    with pytest.raises(ValueError, match="no world state"):
        WindowDataset(hokuyo, "test", WindowConfig(labels="oracle"))


@pytest.mark.slow  # 18 s; the broken index's recovery itself is tests/test_recordings.py
def test_mcap_and_the_broken_index_bag_give_the_same_scans(hokuyo, tmp_path):
    ref, _, _ = episode(hokuyo)
    for name in ("hokuyo_indoor_ros2.mcap", "hokuyo_indoor_ros1_bad_index.bag"):
        out = tmp_path / name
        r = cli("import", str(FIXTURES / name), "--out", str(out))
        assert r.returncode == 0, r.stderr
        ep, _, _ = episode(out)
        np.testing.assert_array_equal(ep.scans, ref.scans)


def test_narrow_fov_scanner_as_a_static_sensor(tmp_path):
    out = tmp_path / "psen"
    r = cli(
        "import",
        str(FIXTURES / "safety_scanner_narrow_fov_ros2.mcap"),
        "--out",
        str(out),
        "--static",
    )
    assert r.returncode == 0, r.stderr
    ep, layout, _ = episode(out)
    assert np.all(ep.poses == 0)
    assert 35 <= ep.scans.shape[0] <= 45  # ~4 s at 10 Hz from bursty timestamps
    assert "warning:" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--topic", "/nope"], "no topic '/nope'"),
        (["--odom", "/odom"], "/odom"),
    ],
)
def test_bad_options_fail_cleanly(tmp_path, args, needle):
    out = tmp_path / "out"
    r = cli("import", str(FIXTURES / "hokuyo_indoor_ros1.bag"), "--out", str(out), *args)
    assert r.returncode == 2 and needle in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("cut", [0.5, 0.9])
def test_truncated_and_garbage_files(tmp_path, cut):
    data = (FIXTURES / "hokuyo_indoor_ros1.bag").read_bytes()
    bad = tmp_path / "cut.bag"
    bad.write_bytes(data[: int(len(data) * cut)])
    out = tmp_path / "out"
    r = cli("import", str(bad), "--out", str(out))
    assert r.returncode == 2 and "cut.bag" in r.stderr and not out.exists()
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00garbage" * 100)
    r = cli("import", str(junk), "--out", str(out))
    assert r.returncode == 2 and "junk.mcap" in r.stderr and not out.exists()


def test_existing_output_is_not_overwritten(hokuyo):
    with pytest.raises(ValueError, match="already exists"):
        import_recording(FIXTURES / "hokuyo_indoor_ros1.bag", hokuyo, ImportOptions())
