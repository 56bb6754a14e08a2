"""`coopuq-dataset import`: a real robot recording as a dataset (labels = future scans).

Steps: read the LaserScan topic (ROS 1 bag, ROS 2 bag or MCAP), cut it where the sensor's
clock breaks (a gap longer than `max_gap`, or a jump back) into stretches that become
episodes, pick 10 Hz ticks in each, find a pose for every tick (odometry topic, TF, a fixed
sensor, or 2-D scan matching by default), map the scans onto the configured beam layout
(no-return readings become max range), check every episode with verify's own rules, and write
them in the usual shard format (`import_output`). Nothing is written unless all of that works.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopuq.data.import_output import DatasetImportError, check_output, write_dataset
from coopuq.data.inspect import check_episode
from coopuq.data.recordings import (
    RawScans,
    RecordingError,
    RecordingWarning,
    read_odometry,
    read_scans,
    read_tf_poses,
)
from coopuq.data.resample import (
    Gap,
    covered_ticks,
    interpolate_poses,
    resample_beams,
    resample_times,
    split_at_gaps,
    true_runs,
    valid_returns,
)
from coopuq.data.scan_matching import scan_match_trajectory
from coopuq.data.schema import BeamLayout, EpisodeData
from coopuq.sim.lidar import beam_angles

__all__ = [
    "DatasetImportError",
    "ImportOptions",
    "RecordingEpisodes",
    "check_episodes",
    "import_recording",
]

SPLITS = ("train", "val", "test")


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
    max_gap: float = 1.0  # s: a longer break in the scans' clock starts a new episode

    def __post_init__(self) -> None:
        if sum(map(bool, (self.odom, self.tf, self.static))) > 1:
            raise ValueError("choose one pose source: odom, tf or static")
        if self.tf is not None:
            parent, sep, child = self.tf.partition(":")
            if not sep or not parent or not child:
                raise ValueError(f"--tf must be PARENT:CHILD, got {self.tf!r}")
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {list(SPLITS)}, got {self.split!r}")
        for name in ("rate_hz", "max_range"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name, least in (("num_beams", 1), ("past", 1), ("future", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
        gap = self.max_gap
        if not (isinstance(gap, int | float) and math.isfinite(gap) and gap >= self.tick):
            raise ValueError(
                f"max_gap must be a finite number of seconds >= one tick ({self.tick:g} s at "
                f"{self.rate_hz:g} Hz), got {gap!r}"
            )

    @property
    def tick(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def pose_source(self) -> str:
        if self.odom:
            return f"odometry {self.odom}"
        if self.tf:
            return f"tf {self.tf}"
        return "static" if self.static else "scan matching"


@dataclass
class RecordingEpisodes:
    """A recording cut into episodes, before it is written."""

    episodes: list[EpisodeData]
    layout: BeamLayout
    topic: str
    scans: int  # scans read (whole revolutions)
    gaps: list[Gap]  # where the scans' clock breaks (receive order)
    starts: list[float]  # sensor stamp (s) of each episode's first tick
    short: int  # stretches left out: too short for one window

    def clock(self) -> dict:
        """Where the episodes come from in the recording (a shard attribute)."""
        return {
            "scans": self.scans,
            "episode_starts": self.starts,
            "gaps": [{"before_scan": g.index, "jump_s": g.jump} for g in self.gaps],
            "short_stretches_left_out": self.short,
        }


def _pose_track(path: Path, opts: ImportOptions) -> tuple[np.ndarray, np.ndarray] | None:
    """(stamps, poses) of the odometry or TF pose source, None for static or scan matching."""
    if opts.odom:
        return read_odometry(path, opts.odom)
    if opts.tf:
        parent, _, child = opts.tf.partition(":")
        return read_tf_poses(path, parent, child)
    return None


def _gap_line(path: Path, raw: RawScans, gaps: list[Gap], episodes: int, opts) -> str:
    shown = [f"{g.jump:+.3g} s before scan {g.index + 1}" for g in gaps[:3]]
    more = f" and {len(gaps) - 3} more" if len(gaps) > 3 else ""
    return (
        f"{path}: {raw.topic}: split into {episodes} episode(s) at {len(gaps)} break(s) in "
        f"the scans' clock (a gap over max_gap {opts.max_gap:g} s, or a jump back): "
        f"{', '.join(shown)}{more} of {len(raw.stamps)} scans"
    )


def _episode(raw: RawScans, index: np.ndarray, ticks, poses, layout, opts, k) -> EpisodeData:
    scans = resample_beams(
        raw.ranges[index], raw.angle_min, raw.angle_increment, raw.range_min, raw.range_max, layout
    )
    vel = np.zeros((len(ticks), 2))
    vel[1:] = np.diff(poses[:, :2], axis=0) / opts.tick
    return EpisodeData(
        scans=scans[:, None].astype(np.float32),
        poses=poses[:, None],
        velocities=vel[:, None].astype(np.float32),
        active=np.ones((len(ticks), 1), bool),
        timestamps=ticks - ticks[0],
        events=[None],
        meta={"source": "real", "episode": k},
    )


def _poses_for(raw: RawScans, index, ticks, track, opts: ImportOptions, path: Path) -> np.ndarray:
    if track is not None:
        return interpolate_poses(*track, ticks)
    if opts.static:
        return np.zeros((len(ticks), 3))
    angles = raw.angle_min + raw.angle_increment * np.arange(raw.ranges.shape[1])
    with np.errstate(all="ignore"):
        poses = scan_match_trajectory(raw.ranges[index], angles, raw.range_min, raw.range_max)
    lost = int((~np.isfinite(poses).all(axis=1)).sum())
    if lost:
        raise RecordingError(
            f"{path}: {raw.topic}: scan matching gave non-finite poses at {lost} of "
            f"{len(ticks)} ticks; import with --static, --odom or --tf instead"
        )
    return poses


def recording_episodes(path: Path, opts: ImportOptions = ImportOptions()) -> RecordingEpisodes:
    """Read a recording and cut and resample it into single-robot episodes (not written)."""
    path = Path(path)
    raw = read_scans(path, opts.topic)
    blind = int((~valid_returns(raw.ranges, raw.range_min, raw.range_max).any(axis=1)).sum())
    if blind:
        warnings.warn(
            f"{path}: {raw.topic}: {blind} of {len(raw.stamps)} scans have no valid reading "
            f"(every range NaN, inf, 0 or outside {raw.range_min:g}..{raw.range_max:g} m); "
            "they import as no return",
            RecordingWarning,
            stacklevel=2,
        )
    stretches, gaps = split_at_gaps(raw.stamps, max_gap=opts.max_gap, max_back=opts.tick)
    track = _pose_track(path, opts)
    layout = BeamLayout(beam_angles(opts.num_beams), opts.max_range)
    window = opts.past + opts.future
    episodes, starts, short, uncovered, unfilled, total = [], [], 0, 0, 0, 0
    for stretch in stretches:
        # each scan fills at most one tick: the ticks of a gap stay gaps (no scan repeated)
        ticks, local = resample_times(
            raw.stamps[stretch], rate_hz=opts.rate_hz, max_gap=opts.max_gap, mode="once"
        )
        keep = local >= 0
        index = stretch[np.where(keep, local, 0)]
        total += len(ticks)
        unfilled += int((~keep).sum())
        if track is not None:
            covered = covered_ticks(ticks, track[0], opts.max_gap)
            uncovered += int((keep & ~covered).sum())
            keep &= covered
        for run in true_runs(keep):
            if run.stop - run.start < window:
                short += 1
                continue
            poses = _poses_for(raw, index[run], ticks[run], track, opts, path)
            try:
                ep = _episode(raw, index[run], ticks[run], poses, layout, opts, len(episodes))
            except RecordingError as err:
                raise RecordingError(f"{path}: {raw.topic}: {err}") from None
            episodes.append(ep)
            starts.append(float(ticks[run][0]))
    if gaps:
        line = _gap_line(path, raw, gaps, len(episodes), opts)
        warnings.warn(line, RecordingWarning, stacklevel=2)
    if unfilled:
        warnings.warn(
            f"{path}: {raw.topic}: {unfilled} of {total} {opts.rate_hz:g} Hz ticks have no scan "
            "of their own and were left as gaps (no scan fills more than one tick)",
            RecordingWarning,
            stacklevel=2,
        )
    if uncovered:
        warnings.warn(
            f"{path}: {uncovered} of {total} ticks have no {opts.pose_source} pose within "
            f"max_gap {opts.max_gap:g} s and were left out",
            RecordingWarning,
            stacklevel=2,
        )
    if not episodes:
        raise RecordingError(
            f"{path}: {raw.topic}: no stretch of {window} ticks ({opts.past} past + "
            f"{opts.future} future at {opts.rate_hz:g} Hz) with scans and poses and no gap "
            f"over max_gap {opts.max_gap:g} s; nothing to import"
        )
    if short:
        warnings.warn(
            f"{path}: {short} stretch(es) shorter than one window ({window} ticks) left out",
            RecordingWarning,
            stacklevel=2,
        )
    return RecordingEpisodes(episodes, layout, raw.topic, len(raw.stamps), gaps, starts, short)


def check_episodes(name: str, episodes: list[EpisodeData], layout: BeamLayout) -> None:
    """verify's episode rules on what is about to be written: a failure is a bug, not data."""
    for k, ep in enumerate(episodes):
        problems = check_episode(name, f"{k:05d}", ep, layout.num_beams, layout.max_range)
        if problems:
            raise DatasetImportError(f"refusing to write a dataset verify rejects: {problems[0]}")


def import_recording(path: Path, out: Path, opts: ImportOptions = ImportOptions()) -> dict:
    """Import `path` into the new dataset directory `out`; returns its index.

    `out` must not exist or be an empty directory. Gaps in the scans' clock, scans without a
    reading and anything left out are reported as RecordingWarnings.
    """
    path, out = Path(path), Path(out)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such recording")
    out = check_output(out)
    rec = recording_episodes(path, opts)
    options = {**dataclasses.asdict(opts), "pose_source": opts.pose_source}
    return write_recording(out, rec, opts, {"recording": path.name, "options": options})


def write_recording(out: Path, rec, opts: ImportOptions, described: dict) -> dict:
    """Check the episodes of `rec` (a recording's or a team's) and write them into `out` as
    one shard of a real dataset, `described` (its source, options) in build.json."""
    name = f"{opts.split}-00000.h5"
    check_episodes(name, rec.episodes, rec.layout)
    cfg = {"source": "real", **described, "past": opts.past, "future": opts.future}
    attrs = {
        "split": opts.split,
        "shard": 0,
        "source": "real",
        "dt": opts.tick,
        "robot_radius": 0.2,
        "seed": 0,
        "clock": rec.clock(),
    }
    return write_dataset(out, name, rec.episodes, rec.layout, cfg, attrs)
