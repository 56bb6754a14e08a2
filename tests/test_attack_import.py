"""Issue 19 §5, the recording cases: odometry quaternions that are all zero or not unit, a
FIFO as the recording, and chunks that inflate to gigabytes (decompression bombs)."""

from __future__ import annotations

import os

import lz4.frame
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import storage_mcap
from rosbags.typesys import Stores, get_typestore

from coopuq.data import bounded_decompress
from coopuq.data.bounded_decompress import ChunkTooLarge, bounded
from coopuq.data.recordings import read_odometry
from tests import recording_factory
from tests.import_helpers import assert_one_line_error, run_import
from tests.recording_factory import recording, write
from tests.time_limit import time_limit


def _scaled_quaternions(monkeypatch, scale) -> None:
    """The factory's odometry with its quaternions multiplied by `scale(k)` (message k)."""
    original, count = recording_factory._odometry, iter(range(10**6))

    def odometry(ts, ns, x, y, yaw):
        msg = original(ts, ns, x, y, yaw)
        q, s = msg.pose.pose.orientation, scale(next(count))
        q.x, q.y, q.z, q.w = q.x * s, q.y * s, q.z * s, q.w * s
        return msg

    monkeypatch.setattr(recording_factory, "_odometry", odometry)


def test_odometry_quaternions_off_unit_are_normalised(tmp_path, monkeypatch):
    rec = recording(20, odometry=True)
    _scaled_quaternions(monkeypatch, lambda k: 0.5 + 0.1 * k)  # 0.5 to 2.4: none unit
    _, poses = read_odometry(write(rec, tmp_path / "odom.bag"), "/odom")
    expected = np.array([yaw for _, _, _, yaw in rec.odometry])  # the yaws the factory drove
    np.testing.assert_allclose(poses[:, 2], expected, atol=1e-9)


def test_all_zero_odometry_quaternions_are_refused(tmp_path, monkeypatch, capsys):
    rec = recording(20, odometry=True)
    _scaled_quaternions(monkeypatch, lambda k: 0.0 if k in (3, 7) else 1.0)
    path = write(rec, tmp_path / "odom.bag")
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--odom", "/odom")
    assert_one_line_error(rc, err, "/odom: 2 of 20 odometry orientations are the all-zero")
    assert "(first: message 4)" in err and not (tmp_path / "out").exists()


def test_a_fifo_as_the_recording_is_refused_without_hanging(tmp_path, capsys):
    fifo = tmp_path / "scan.bag"
    os.mkfifo(fifo)
    with time_limit(5):
        rc, _, err = run_import(capsys, fifo, tmp_path / "out", "--static")
    assert_one_line_error(rc, err, "scan.bag", "the recording is a FIFO, not a regular file")


@pytest.mark.parametrize("kind", ["lz4", "zstd", "bz2"])
def test_a_chunk_is_decompressed_only_up_to_its_cap(kind):
    data = {"lz4": lz4.frame.compress, "zstd": bounded_decompress.zstd.compress}.get(
        kind, bounded_decompress.bz2.compress
    )(b"\0" * 100_000)
    assert bounded(kind, data + data, limit=200_000) == b"\0" * 200_000  # two frames
    with pytest.raises(ChunkTooLarge, match=f"a {kind} chunk inflates past 150,000 bytes"):
        bounded(kind, data + data, limit=150_000)
    with pytest.raises(ValueError, match="truncated"):
        bounded(kind, data[: len(data) // 2])


def test_rosbags_mcap_reader_decompresses_through_the_cap(monkeypatch):
    monkeypatch.setattr(bounded_decompress, "MAX_CHUNK_BYTES", 1000)
    bomb = bounded_decompress.zstd.compress(b"\0" * 10_000)
    with pytest.raises(ChunkTooLarge, match="declares 10,000 bytes uncompressed"):
        storage_mcap.decompress(bomb, "zstd", 10_000, 0)
    with pytest.raises(ChunkTooLarge, match="inflates past 1,000 bytes"):
        storage_mcap.decompress(bomb, "zstd", 500, 0)  # a header that lies


def _lz4_bag(path):
    ts = get_typestore(Stores.ROS1_NOETIC)
    writer = Writer1(path)
    writer.set_compression(Writer1.CompressionFormat.LZ4)
    with writer:
        conn = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        for scan in recording(30).scans:
            msg = recording_factory._laser_scan(ts, scan)
            writer.write(conn, scan.stamp_ns, ts.serialize_ros1(msg, "sensor_msgs/msg/LaserScan"))
    return path


@pytest.mark.parametrize("name", ["scan.bag", "scan.bag.active"])  # rosbags', then ours
def test_a_ros1_lz4_chunk_past_the_cap_is_refused_in_one_line(tmp_path, capsys, monkeypatch, name):
    path = _lz4_bag(tmp_path / name)
    rc, _, err = run_import(capsys, path, tmp_path / "ok", "--static")
    assert rc == 0, err
    monkeypatch.setattr(bounded_decompress, "MAX_CHUNK_BYTES", 1000)
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--static")
    assert_one_line_error(rc, err, name)
    assert "1,000" in err and not (tmp_path / "out").exists()
