"""`coopuq-dataset import`: a real robot recording as a dataset (labels = future scans).

Steps: read the LaserScan topic (ROS 1 bag, ROS 2 bag or MCAP), pick 10 Hz ticks, find a pose
for every tick (odometry topic, TF, a fixed sensor, or 2-D scan matching by default), map the
scans onto the configured beam layout (no-return readings become max range), and write one
single-robot episode in the usual shard format. The result is built in a temporary directory
and renamed at the end, so a failed import leaves no output directory behind.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopuq import __version__
from coopuq.data.build import INDEX, shard_entry, write_json_atomic
from coopuq.data.recordings import read_odometry, read_scans, read_tf_poses
from coopuq.data.resample import interpolate_poses, resample_beams, resample_times
from coopuq.data.scan_matching import scan_match_trajectory
from coopuq.data.schema import LABELS_SCANS, SCHEMA_VERSION, BeamLayout, EpisodeData
from coopuq.data.shards import config_hash, write_shard
from coopuq.sim.lidar import beam_angles


@dataclass(frozen=True)
class ImportOptions:
    topic: str | None = None
    odom: str | None = None
    tf: str | None = None  # "parent:child"
    static: bool = False
    split: str = "test"
    rate_hz: float = 10.0
    num_beams: int = 720
    max_range: float = 7.0
    past: int = 5
    future: int = 5

    @property
    def pose_source(self) -> str:
        if self.odom:
            return f"odometry {self.odom}"
        if self.tf:
            return f"tf {self.tf}"
        return "static" if self.static else "scan matching"


def _poses(path: Path, opts: ImportOptions, raw, ticks: np.ndarray, index: np.ndarray):
    if opts.odom:
        stamps, poses = read_odometry(path, opts.odom)
        return interpolate_poses(stamps, poses, ticks)
    if opts.tf:
        parent, sep, child = opts.tf.partition(":")
        if not sep or not parent or not child:
            raise ValueError(f"--tf must be PARENT:CHILD, got {opts.tf!r}")
        stamps, poses = read_tf_poses(path, parent, child)
        return interpolate_poses(stamps, poses, ticks)
    if opts.static:
        return np.zeros((len(ticks), 3))
    angles = raw.angle_min + raw.angle_increment * np.arange(raw.ranges.shape[1])
    return scan_match_trajectory(raw.ranges[index], angles, raw.range_min, raw.range_max)


def recording_episode(path: Path, opts: ImportOptions) -> tuple[EpisodeData, BeamLayout]:
    """Read and resample one recording into a single-robot episode."""
    raw = read_scans(path, opts.topic)
    ticks, index = resample_times(raw.stamps, rate_hz=opts.rate_hz)
    layout = BeamLayout(beam_angles(opts.num_beams), opts.max_range)
    scans = resample_beams(
        raw.ranges[index], raw.angle_min, raw.angle_increment, raw.range_min, raw.range_max, layout
    )
    poses = _poses(path, opts, raw, ticks, index)
    dt = 1.0 / opts.rate_hz
    vel = np.zeros((len(ticks), 2))
    if len(ticks) > 1:
        vel[1:] = np.diff(poses[:, :2], axis=0) / dt
    meta = {
        "source": "real",
        "recording": path.name,
        "topic": raw.topic,
        "frame_id": raw.frame_id,
        "pose_source": opts.pose_source,
        "episode": 0,
    }
    ep = EpisodeData(
        scans=scans[:, None].astype(np.float32),
        poses=poses[:, None],
        velocities=vel[:, None].astype(np.float32),
        active=np.ones((len(ticks), 1), bool),
        timestamps=ticks - ticks[0],
        events=[None],
        meta=meta,
    )
    return ep, layout


def import_recording(path: Path, out: Path, opts: ImportOptions = ImportOptions()) -> dict:
    """Import `path` into the new dataset directory `out`; returns its index."""
    path, out = Path(path), Path(out)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such recording")
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"{out}: already exists and is not empty")
    ep, layout = recording_episode(path, opts)
    cfg = {
        "source": "real",
        "recording": path.name,
        "options": opts.__dict__ | {},
        "past": opts.past,
        "future": opts.future,
    }
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        name = f"{opts.split}-00000.h5"
        attrs = {
            "split": opts.split,
            "shard": 0,
            "source": "real",
            "labels": LABELS_SCANS,
            "dt": 1.0 / opts.rate_hz,
            "robot_radius": 0.2,
            "seed": 0,
            "config": cfg,
            "config_hash": config_hash(cfg),
        }
        write_shard(tmp / name, [ep], layout, attrs)
        entry = shard_entry(tmp / name, opts.past, opts.future)
        index = {
            "schema_version": SCHEMA_VERSION,
            "coopuq_version": __version__,
            "config": cfg,
            "config_hash": config_hash(cfg),
            "seed": 0,
            "labels": LABELS_SCANS,
            "source": "real",
            "shards": [entry],
            "splits": {opts.split: {"episodes": 1, "samples": entry["samples"]}},
        }
        write_json_atomic(tmp / INDEX, index)
        if out.exists():
            out.rmdir()
        os.replace(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return index
