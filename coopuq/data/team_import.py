"""Several robots' recordings as one cooperative dataset: every robot in every episode.

The robots are LaserScan topics of one recording (each robot's pose from TF: the common
frame `frame` to the frame its scans are stamped in), or one recording per robot (TF to the
same common frame, or a given initial pose per robot with odometry, scan matching or a fixed
sensor after it). Each robot's scans are cut where its clock breaks (`split_at_gaps`, the same
gap and jump-back rules as a single-robot import) and put on ONE 10 Hz grid
``t0 + k / rate_hz`` (t0: the earliest scan of any robot): within a stretch each scan fills
at most one tick, as `resample_times` (mode "once") does for one robot. Where a robot has no
scan (before its recording starts, across its gaps, after it ends) or no pose, it is
inactive, as a simulated robot that has left: its scans read no return and its pose holds the
nearest known one (finite, never used). Episodes are the runs of consecutive ticks with at least
one active robot; those without a complete window of any robot are left out.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopuq.data.import_output import check_output
from coopuq.data.importer import ImportOptions, write_recording
from coopuq.data.laser_scans import RawScans
from coopuq.data.recordings import (
    LASER_SCANS,
    RecordingError,
    RecordingWarning,
    list_topics,
    read_odometry,
    read_scans,
    read_tf_poses,
)
from coopuq.data.resample import (
    covered_ticks,
    interpolate_poses,
    once_per_tick,
    resample_beams,
    split_at_gaps,
    true_runs,
)
from coopuq.data.scan_matching import scan_match_trajectory
from coopuq.data.schema import BeamLayout, EpisodeData
from coopuq.geometry import frame_to_world, wrap_angle
from coopuq.perception.windows import complete_windows
from coopuq.sim.lidar import beam_angles

__all__ = ["RobotSource", "TeamOptions", "import_team", "robot_sources", "team_episodes"]

_SLACK = 1e-6  # s: epoch stamps in float64 carry ~0.2 us of rounding


@dataclass(frozen=True)
class TeamOptions:
    """How the robots of a cooperative import share a frame (ImportOptions: the rest)."""

    frame: str | None = None  # common TF frame (map, odom, world): pose = TF frame -> scan frame
    initial_poses: tuple[tuple[float, float, float], ...] = ()  # one per robot, in a shared frame


@dataclass(frozen=True)
class RobotSource:
    recording: Path
    topic: str
    initial_pose: tuple[float, float, float] | None = None


def robot_sources(
    recordings: list[Path], topics: tuple[str, ...], team: TeamOptions
) -> list[RobotSource]:
    """The robots: one per topic of a single recording, or one per recording (`topics` then
    empty, or one topic used in each). With `frame` and no topic, every LaserScan topic."""
    recordings = [Path(r) for r in recordings]
    if len(recordings) > 1:
        if len(topics) > 1:
            raise ValueError("with one recording per robot pass at most one --topic (used in each)")
        pairs = [(r, topics[0] if topics else _only_scan_topic(r)) for r in recordings]
    else:
        (rec,) = recordings
        pairs = [(rec, t) for t in (topics or _scan_topics(rec))]
    if team.initial_poses and len(team.initial_poses) != len(pairs):
        raise ValueError(
            f"{len(team.initial_poses)} --initial-pose for {len(pairs)} robots; give one per robot"
        )
    poses = team.initial_poses or (None,) * len(pairs)
    for pose in team.initial_poses:
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f"--initial-pose must be three finite numbers X,Y,THETA, got {pose}")
    return [RobotSource(r, t, p) for (r, t), p in zip(pairs, poses, strict=True)]


def _scan_topics(path: Path) -> list[str]:
    found = sorted((t for t, m in list_topics(path).items() if m in LASER_SCANS), key=_natural)
    if not found:
        raise RecordingError(f"{path}: no LaserScan topic; nothing to import")
    return found


def _only_scan_topic(path: Path) -> str:
    found = _scan_topics(path)
    if len(found) > 1:
        raise RecordingError(f"{path}: several LaserScan topics {found}; pass --topic")
    return found[0]


def _natural(name: str) -> tuple:
    """/robot_2/scan before /robot_10/scan."""
    digits = "".join(c if c.isdigit() else " " for c in name).split()
    return (name.rstrip("0123456789/_scan"), [int(d) for d in digits], name)


def _compose(origin: tuple[float, float, float], relative: np.ndarray) -> np.ndarray:
    """Poses (T, 3) given in the frame of the pose `origin` (x, y, theta), in origin's frame."""
    o = np.asarray(origin, dtype=np.float64)
    xy = frame_to_world(relative[:, :2], o)
    return np.column_stack([xy, wrap_angle(relative[:, 2] + o[2])])


def _track(src: RobotSource, raw: RawScans, opts: ImportOptions, team: TeamOptions):
    """(stamps, poses) of the robot's pose source in the shared frame, or None for scan matching
    (done per run of ticks, from the initial pose)."""
    if team.frame is not None:
        return read_tf_poses(src.recording, team.frame, raw.frame_id)
    if opts.static:
        return np.zeros(1), np.asarray([src.initial_pose or (0.0, 0.0, 0.0)], dtype=np.float64)
    if opts.odom:
        stamps, poses = read_odometry(src.recording, opts.odom)
        if src.initial_pose is None:
            return stamps, poses
        first = poses[0]
        rel = np.column_stack(
            [
                frame_to_world(poses[:, :2] - first[:2], np.array([0.0, 0.0, -first[2]])),
                poses[:, 2] - first[2],
            ]
        )
        return stamps, _compose(src.initial_pose, rel)
    return None


@dataclass
class _Robot:
    """One robot on the common grid: the ticks it has a scan and a pose for."""

    topic: str
    ticks: np.ndarray  # (K,) int64 grid indices, increasing
    scans: np.ndarray  # (K, B) float32, on the dataset's beam layout
    poses: np.ndarray  # (K, 3) float64 in the shared frame
    gaps: int  # breaks in its scans' clock
    scans_read: int
    dropped: int  # ticks with a scan but no pose


def _grid_ticks(
    raw: RawScans, t0: float, opts: ImportOptions
) -> tuple[np.ndarray, np.ndarray, int]:
    """(grid indices (K,), scan index (K,), gaps) of the robot's scans on t0 + k / rate_hz.

    Stretch by stretch (`split_at_gaps`), each tick within a stretch takes a scan at most once
    (`resample_times`' mode "once", as a single-robot import); a tick that two stretches claim
    (the clock jumped back) keeps the first's."""
    stretches, gaps = split_at_gaps(raw.stamps, max_gap=opts.max_gap, max_back=opts.tick)
    picked: dict[int, int] = {}
    for stretch in stretches:
        s = raw.stamps[stretch]
        lo = math.ceil((s[0] - t0) * opts.rate_hz - _SLACK)
        hi = math.floor((s[-1] - t0) * opts.rate_hz + _SLACK)
        ks = np.arange(lo, hi + 1, dtype=np.int64)
        # each scan fills at most one tick: the ticks of a gap stay gaps (no scan repeated)
        once = once_per_tick(s, t0 + ks / opts.rate_hz, opts.rate_hz)
        for k, j in zip(ks[once >= 0].tolist(), stretch[once[once >= 0]].tolist(), strict=True):
            picked.setdefault(k, j)
    ticks = np.array(sorted(picked), dtype=np.int64)
    return ticks, np.array([picked[k] for k in ticks.tolist()], np.int64), len(gaps)


def _scan_matched(src: RobotSource, raw: RawScans, index: np.ndarray) -> np.ndarray:
    angles = raw.angle_min + raw.angle_increment * np.arange(raw.ranges.shape[1])
    with np.errstate(all="ignore"):
        rel = scan_match_trajectory(raw.ranges[index], angles, raw.range_min, raw.range_max)
    if not np.isfinite(rel).all():
        raise RecordingError(
            f"{src.recording}: {raw.topic}: scan matching gave non-finite poses; "
            "import with --frame, --odom or --static instead"
        )
    return _compose(src.initial_pose or (0.0, 0.0, 0.0), rel)


def _robot(src: RobotSource, raw: RawScans, t0: float, opts, team, layout) -> _Robot:
    """The robot's scans and poses at every grid tick it has both for."""
    ticks, index, gaps = _grid_ticks(raw, t0, opts)
    track = _track(src, raw, opts, team)
    poses = np.zeros((ticks.size, 3))
    if track is not None:
        times = t0 + ticks / opts.rate_hz
        ok = covered_ticks(times, track[0], opts.max_gap)
        if ok.any():
            poses[ok] = interpolate_poses(track[0], track[1], times[ok])
    else:
        # Scan matching places the first run of consecutive ticks only: after a gap there is
        # nothing to anchor the robot to.
        ok = np.zeros(ticks.size, bool)
        if ticks.size:
            run = true_runs(np.concatenate([[True], np.diff(ticks) == 1]))[0]
            ok[run] = True
            poses[run] = _scan_matched(src, raw, index[run])
    scans = resample_beams(
        raw.ranges[index[ok]],
        raw.angle_min,
        raw.angle_increment,
        raw.range_min,
        raw.range_max,
        layout,
    )
    dropped = int((~ok).sum())
    return _Robot(raw.topic, ticks[ok], scans, poses[ok], gaps, len(raw.stamps), dropped)


def _hold(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """values (T, D) with the rows where `known` is False replaced by the nearest known row."""
    idx = np.flatnonzero(known)
    rows = np.arange(len(values))
    pos = np.clip(np.searchsorted(idx, rows), 0, idx.size - 1)
    before, after = idx[np.maximum(pos - 1, 0)], idx[pos]
    nearest = np.where(np.abs(rows - before) <= np.abs(after - rows), before, after)
    return values[nearest]


def _episode(grid: np.ndarray, robots: list[_Robot], layout: BeamLayout, opts, k: int):
    """The episode over the consecutive grid ticks `grid` (T,)."""
    t_len, n = grid.size, len(robots)
    scans = np.full((t_len, n, layout.num_beams), layout.max_range, np.float32)
    poses = np.zeros((t_len, n, 3))
    vel = np.zeros((t_len, n, 2), np.float32)
    active = np.zeros((t_len, n), bool)
    for i, r in enumerate(robots):
        lo, hi = np.searchsorted(r.ticks, [grid[0], grid[-1] + 1])
        rows = r.ticks[lo:hi] - grid[0]
        active[rows, i] = True
        scans[rows, i] = r.scans[lo:hi]
        if rows.size:
            poses[:, i] = _hold(_scatter(rows, r.poses[lo:hi], t_len), active[:, i])
        both = active[1:, i] & active[:-1, i]
        vel[1:, i][both] = (np.diff(poses[:, i, :2], axis=0)[both] / opts.tick).astype(np.float32)
    return EpisodeData(
        scans=scans,
        poses=poses,
        velocities=vel,
        active=active,
        timestamps=(grid - grid[0]) / opts.rate_hz,
        events=[None] * n,
        meta={"source": "real", "episode": k, "robots": [r.topic for r in robots]},
    )


def _scatter(rows: np.ndarray, values: np.ndarray, t_len: int) -> np.ndarray:
    out = np.zeros((t_len, values.shape[1]))
    out[rows] = values
    return out


@dataclass
class TeamEpisodes:
    """A cooperative recording cut into episodes, before it is written."""

    episodes: list[EpisodeData]
    layout: BeamLayout
    robots: list[_Robot]
    t0: float  # s: the grid's origin, the earliest scan of any robot
    starts: list[float]  # s: each episode's first tick on the recordings' clock
    short: int  # runs of ticks left out: no robot has a complete window in them

    def clock(self) -> dict:
        """Where the episodes come from in the recordings (a shard attribute)."""
        return {
            "grid_origin_s": self.t0,
            "episode_starts": self.starts,
            "robots": [
                {"topic": r.topic, "scans": r.scans_read, "gaps": r.gaps, "no_pose": r.dropped}
                for r in self.robots
            ],
            "short_stretches_left_out": self.short,
        }


def _check_sources(sources: list[RobotSource], opts: ImportOptions, team: TeamOptions) -> None:
    if opts.tf:
        raise ValueError("--tf names one robot's frames; for several robots give --frame COMMON")
    if team.frame is not None and (opts.odom or opts.static or team.initial_poses):
        raise ValueError(
            "--frame gives every robot's pose; leave out --odom, --static and --initial-pose"
        )
    if len(sources) > 1 and team.frame is None and not team.initial_poses:
        raise ValueError(
            f"{len(sources)} robots need poses in a shared frame: give --frame (TF to a common "
            "map/odom frame) or one --initial-pose X,Y,THETA per robot"
        )
    if opts.odom and len({s.recording for s in sources}) < len(sources):
        raise ValueError("--odom with several robots needs one recording per robot")


def _warn(line: str) -> None:
    warnings.warn(line, RecordingWarning, stacklevel=3)


def team_episodes(
    sources: list[RobotSource], opts: ImportOptions, team: TeamOptions
) -> TeamEpisodes:
    """Read every robot's recording and cut the team's grid into episodes (not written)."""
    _check_sources(sources, opts, team)
    raws = [read_scans(s.recording, s.topic) for s in sources]
    t0 = min(float(r.stamps.min()) for r in raws)
    layout = BeamLayout(beam_angles(opts.num_beams), opts.max_range)
    robots = [_robot(s, r, t0, opts, team, layout) for s, r in zip(sources, raws, strict=True)]
    for src, r in zip(sources, robots, strict=True):
        if r.gaps:
            _warn(
                f"{src.recording}: {r.topic}: {r.gaps} break(s) in the scans' clock (a gap "
                f"over max_gap {opts.max_gap:g} s, or a jump back); the robot is inactive there"
            )
        if r.dropped:
            _warn(
                f"{src.recording}: {r.topic}: {r.dropped} of {r.dropped + r.ticks.size} ticks "
                "have no pose and were left out (the robot is inactive there)"
            )
    ticks = np.unique(np.concatenate([r.ticks for r in robots]))
    window = opts.past + opts.future
    episodes, starts, short = [], [], 0
    for run in true_runs(np.concatenate([[True], np.diff(ticks) == 1])) if ticks.size else []:
        grid = ticks[run]
        ep = _episode(grid, robots, layout, opts, len(episodes))
        if not complete_windows(ep.active, window).any():
            short += 1
            continue
        episodes.append(ep)
        starts.append(t0 + float(grid[0]) / opts.rate_hz)
    _warn_alone(sources, episodes)
    if not episodes:
        raise RecordingError(
            f"{sources[0].recording}: no stretch of {window} ticks ({opts.past} past + "
            f"{opts.future} future at {opts.rate_hz:g} Hz) in which a robot has scans and poses; "
            "nothing to import"
        )
    if short:
        _warn(f"{short} stretch(es) without a complete window ({window} ticks) left out")
    return TeamEpisodes(episodes, layout, robots, t0, starts, short)


def _warn_alone(sources: list[RobotSource], episodes: list[EpisodeData]) -> None:
    """A robot never active beside another: its recording's clock may not match the others'."""
    if len(sources) < 2:
        return
    for i, src in enumerate(sources):
        together = any(
            (ep.active[:, i] & np.delete(ep.active, i, axis=1).any(axis=1)).any() for ep in episodes
        )
        if not together:
            _warn(
                f"{src.recording}: {src.topic}: never active together with another robot; "
                "do the recordings share a clock?"
            )


def import_team(
    recordings: list[Path],
    out: Path,
    opts: ImportOptions,
    topics: tuple[str, ...],
    team: TeamOptions,
) -> dict:
    """Import several robots (`robot_sources`) into the new dataset directory `out`."""
    for path in recordings:
        if not Path(path).exists():
            raise FileNotFoundError(f"{path}: no such recording")
    out = check_output(Path(out))
    sources = robot_sources(recordings, topics, team)
    rec = team_episodes(sources, opts, team)
    described = {
        "recording": ", ".join(sorted({Path(s.recording).name for s in sources})),
        "robots": [
            {"recording": Path(s.recording).name, "topic": s.topic, "initial_pose": s.initial_pose}
            for s in sources
        ],
        "options": {**dataclasses.asdict(opts), "pose_source": _pose_source(opts, team)},
        "team": dataclasses.asdict(team),
    }
    return write_recording(out, rec, opts, described)


def _pose_source(opts: ImportOptions, team: TeamOptions) -> str:
    if team.frame is not None:
        return f"tf {team.frame} -> each scan's frame"
    base = opts.pose_source
    return f"{base} from --initial-pose" if team.initial_poses else base
