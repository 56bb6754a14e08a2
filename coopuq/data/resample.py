"""Resampling real recordings onto the dataset's conventions: beams, 10 Hz ticks and poses.

A recording's LiDAR has its own field of view, beam spacing and validity rules; the dataset's
scans use one `BeamLayout` (docs/conventions.md: beam k at -pi + k 2 pi / B, 7 m) where a beam
with no return reads `layout.max_range`. Recordings are also timed by their sensors, not by the
10 Hz simulation clock, so scans are picked per tick and poses are interpolated at the picked times.
A sensor's clock can also jump (a clock reset, an NTP step, a recording paused and resumed):
`split_at_gaps` cuts the scans into stretches of a continuous clock first, and
`resample_times` refuses to put ticks across a gap, so no scan is ever repeated over one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopuq.data.recording_errors import RecordingError
from coopuq.data.schema import BeamLayout
from coopuq.geometry import wrap_angle

__all__ = [
    "Gap",
    "covered_ticks",
    "interpolate_poses",
    "resample_beams",
    "resample_times",
    "split_at_gaps",
    "true_runs",
    "valid_returns",
]

_TWO_PI = 2.0 * math.pi
# Seconds by which a sample may miss a tick and still count as on it: epoch stamps in float64
# carry about 0.2 us of rounding.
_TICK_SLACK = 1e-6


def valid_returns(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """Readings that are real returns, same shape as `ranges` (bool).

    A return is finite, > 0 (many drivers write 0 for "no echo" even when range_min is 0) and
    within [range_min, range_max].
    """
    r = np.asarray(ranges)
    with np.errstate(invalid="ignore"):
        return np.isfinite(r) & (r > 0.0) & (r >= range_min) & (r <= range_max)


def _layout_spacing(angles: np.ndarray) -> float:
    """Angular width (rad) of one target beam's sector: the median circular gap, (B,) → float."""
    if angles.shape[0] == 1:
        return _TWO_PI
    a = np.sort(wrap_angle(angles))
    gaps = np.diff(np.append(a, a[0] + _TWO_PI))
    return float(np.median(gaps))


def _nearest_target(phi: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For angles phi (N,), the nearest target angle (circularly) among targets (B,).

    Returns (index (N,) int64 into targets, circular distance (N,) rad).
    """
    order = np.argsort(wrap_angle(targets), kind="stable")
    a = wrap_angle(targets)[order]
    p = wrap_angle(phi)
    hi = np.searchsorted(a, p) % a.shape[0]
    lo = (hi - 1) % a.shape[0]
    d_hi = np.abs(wrap_angle(a[hi] - p))
    d_lo = np.abs(wrap_angle(a[lo] - p))
    pick = np.where(d_lo <= d_hi, lo, hi)
    return order[pick], np.minimum(d_lo, d_hi)


def _check_sensor(ranges: np.ndarray, angle_increment: float, layout: BeamLayout) -> None:
    """Raise RecordingError for a sensor description that cannot be mapped onto `layout`."""
    if ranges.ndim != 2 or ranges.shape[1] == 0:
        raise RecordingError(
            f"scans must have shape (T, B_src) with B_src >= 1, got {ranges.shape}"
        )
    if not (math.isfinite(angle_increment) and angle_increment > 0.0):
        raise RecordingError(
            f"angle_increment must be finite and > 0, got {angle_increment!r} "
            "(a clockwise sensor needs its beams reversed first)"
        )
    span = ranges.shape[1] * angle_increment
    if span > _TWO_PI + angle_increment:
        raise RecordingError(
            f"{ranges.shape[1]} beams at {angle_increment:.6g} rad span {math.degrees(span):.1f}"
            " deg > 360 deg: angle_increment does not match the number of beams"
        )
    if layout.num_beams < 1 or not (math.isfinite(layout.max_range) and layout.max_range > 0):
        raise RecordingError(f"bad target layout: {layout.num_beams} beams, {layout.max_range} m")


def resample_beams(
    ranges: np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    layout: BeamLayout,
) -> np.ndarray:
    """Map scans (T, B_src) of a sensor onto `layout` → (T, B) float32.

    Source beam j points at angle_min + j * angle_increment (any multiple of 2 pi off is
    fine). Target beam k owns the sector layout.angles[k] +- s/2, s = the layout's spacing,
    and reads the minimum valid return (`valid_returns`) among the source beams pointing
    into that sector, the nearest obstacle being what an occupancy grid must not miss. A
    target sector that no source beam points into (a source sparser than the target) takes
    the source beam whose own footprint (its angle +- angle_increment / 2) contains the
    target's direction. Invalid readings, and target beams outside the sensor's field of
    view, read layout.max_range ("no return"); returns beyond it are clipped to it.
    """
    r = np.asarray(ranges, dtype=np.float32)
    _check_sensor(r, float(angle_increment), layout)
    n_src = r.shape[1]
    targets = np.asarray(layout.angles, dtype=np.float64)
    spacing = _layout_spacing(targets)
    phi = angle_min + angle_increment * np.arange(n_src, dtype=np.float64)
    tgt, dist = _nearest_target(phi, targets)
    in_sector = dist <= 0.5 * spacing + 1e-12

    # Footprint fallback: source beam j covers [phi_j - inc/2, phi_j + inc/2).
    offset = np.mod(targets - angle_min + 0.5 * angle_increment, _TWO_PI)
    foot = np.floor(offset / angle_increment)  # float: a tiny increment overflows int64
    in_fov = foot < n_src
    j_foot = np.where(in_fov, foot, 0).astype(np.int64)
    if not (in_sector.any() or in_fov.any()):
        raise RecordingError(
            f"the sensor's beams ({math.degrees(phi[0]):.1f} to {math.degrees(phi[-1]):.1f} deg)"
            " fall into no beam of the target layout"
        )

    inf = np.float32(np.inf)
    masked = np.where(valid_returns(r, range_min, range_max), r, inf)
    out = np.full((r.shape[0], targets.shape[0]), inf, dtype=np.float32)
    src = np.flatnonzero(in_sector)
    if src.size:
        order = src[np.argsort(tgt[src], kind="stable")]
        owners, starts = np.unique(tgt[order], return_index=True)
        out[:, owners] = np.minimum.reduceat(masked[:, order], starts, axis=1)
    has_sector = np.zeros(targets.shape[0], dtype=bool)
    has_sector[tgt[src]] = True
    fallback = np.flatnonzero(~has_sector & in_fov)
    out[:, fallback] = masked[:, j_foot[fallback]]
    return np.minimum(out, np.float32(layout.max_range))


@dataclass(frozen=True)
class Gap:
    """Where a recording's clock breaks: scan `index` (receive order) starts a new stretch."""

    index: int
    before: float  # s: the latest stamp of the stretch before
    after: float  # s: the stamp of scan `index`

    @property
    def jump(self) -> float:
        """Seconds the clock moved: > 0 a gap or a jump forward, < 0 a jump back."""
        return self.after - self.before


def split_at_gaps(
    stamps: np.ndarray, *, max_gap: float = 1.0, max_back: float = 0.1
) -> tuple[list[np.ndarray], list[Gap]]:
    """Cut stamps (T,) float64 seconds, in receive order, into stretches of a continuous clock.

    A new stretch starts at a stamp more than `max_gap` after the latest stamp so far (a gap
    in the data, or the clock jumping forward) or more than `max_back` before it (the clock
    going back). Smaller steps back are messages delivered out of order: they stay in their
    stretch and are sorted into place. Within a stretch, consecutive sorted stamps are then
    at most max(max_gap, max_back) apart.

    Returns (one int64 index array per stretch, into `stamps`, sorted by stamp (stable);
    the gaps between consecutive stretches). Empty stamps give ([], []).
    """
    s = np.asarray(stamps, dtype=np.float64)
    if s.ndim != 1 or not np.isfinite(s).all():
        raise ValueError(f"stamps must be a finite (T,) array, got shape {s.shape}")
    for name, value in (("max_gap", max_gap), ("max_back", max_back)):
        if not (value > 0):  # inf is allowed: no limit
            raise ValueError(f"{name} must be > 0, got {value!r}")
    starts, gaps = [0] if s.size else [], []
    latest = s[0] if s.size else 0.0
    for k in range(1, s.size):
        t = s[k]
        if t > latest + max_gap + _TICK_SLACK or t < latest - max_back - _TICK_SLACK:
            starts.append(k)
            gaps.append(Gap(k, float(latest), float(t)))
            latest = t
        elif t > latest:
            latest = t
    bounds = [*starts, s.size]
    pieces = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=False):
        pieces.append(a + np.argsort(s[a:b], kind="stable"))
    return pieces, gaps


def resample_times(
    stamps: np.ndarray, *, rate_hz: float = 10.0, mode: str = "latest", max_gap: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Pick one sample per tick of a fixed-rate clock started at the first stamp.

    stamps (T,) float64 seconds, in any order, duplicates allowed, sorted at most `max_gap`
    seconds apart: a longer gap is a ValueError (cut the stamps with `split_at_gaps` first),
    so no sample is repeated over a gap and the number of ticks stays within
    T * max_gap * rate_hz + 1 (max_gap=math.inf lifts the limit). Ticks are
    t0 + k / rate_hz for k = 0..K, t0 = min(stamps), the last tick at or before max(stamps);
    a sample within 1 us of a tick counts as on it.
    mode "latest": the latest sample at or before each tick (causal; among equal stamps the
    one that comes last in `stamps`). mode "nearest": the nearest sample within half a
    period, -1 where there is none (mask those ticks before indexing with the result).
    mode "once": every sample fills at most one tick, so none is repeated over the ticks of a
    gap: in time order, each tick takes the earliest sample not taken yet within
    `ONCE_WINDOW` periods of it, -1 where there is none (a gap; a sensor's jitter of a few
    milliseconds fills every tick).

    Returns (ticks (K+1,) float64, index (K+1,) int64 into `stamps`); apply `index` to any
    per-sample array (ranges[index]). Empty stamps give two empty arrays.
    """
    s = np.asarray(stamps, dtype=np.float64)
    if s.ndim != 1 or not np.isfinite(s).all():
        raise ValueError(f"stamps must be a finite (T,) array, got shape {s.shape}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz!r}")
    if mode not in ("latest", "nearest", "once"):
        raise ValueError(f"mode must be 'latest', 'nearest' or 'once', got {mode!r}")
    if not (max_gap > 0):
        raise ValueError(f"max_gap must be > 0, got {max_gap!r}")
    if s.size == 0:
        return np.zeros(0), np.zeros(0, dtype=np.int64)
    order = np.argsort(s, kind="stable")
    ss = s[order]
    if ss.size > 1:
        steps = np.diff(ss)
        k = int(np.argmax(steps))
        if steps[k] > max_gap:
            raise ValueError(
                f"stamps have a gap of {steps[k]:.6g} s (after {ss[k]:.6f} s) > max_gap "
                f"{max_gap:g} s; cut them into stretches with split_at_gaps first"
            )
    count = int(math.floor((ss[-1] - ss[0] + _TICK_SLACK) * rate_hz)) + 1
    ticks = ss[0] + np.arange(count, dtype=np.float64) / rate_hz
    latest = np.searchsorted(ss, ticks + _TICK_SLACK, side="right") - 1
    if mode == "latest":
        return ticks, order[latest]
    if mode == "once":
        return ticks, _each_once(ss, ticks, ONCE_WINDOW / rate_hz, order)
    nxt = np.minimum(latest + 1, ss.size - 1)
    # Among equal stamps take the last one, as "latest" does.
    nxt = np.searchsorted(ss, ss[nxt], side="right") - 1
    take_next = np.abs(ss[nxt] - ticks) < np.abs(ss[latest] - ticks)
    pick = np.where(take_next, nxt, latest)
    ok = np.abs(ss[pick] - ticks) <= 0.5 / rate_hz + _TICK_SLACK
    return ticks, np.where(ok, order[pick], -1)


ONCE_WINDOW = 1.0  # periods: a sample this far from a tick may still fill it (jitter)


def once_per_tick(stamps: np.ndarray, ticks: np.ndarray, rate_hz: float) -> np.ndarray:
    """mode "once" of `resample_times` on given ticks (K,) of a `rate_hz` clock: the index into
    `stamps` (T,) of the sample that fills each tick, each sample at most once, -1 for none."""
    order = np.argsort(np.asarray(stamps, np.float64), kind="stable")
    ss = np.asarray(stamps, np.float64)[order]
    return _each_once(ss, np.asarray(ticks, np.float64), ONCE_WINDOW / rate_hz, order)


def _each_once(ss: np.ndarray, ticks: np.ndarray, window: float, order: np.ndarray) -> np.ndarray:
    """For sorted samples `ss` and ticks (K,): the index into the original samples (`order`
    maps sorted to original) that fills each tick, each sample at most once, -1 for none."""
    out = np.full(ticks.shape[0], -1, dtype=np.int64)
    j = 0
    for k, tick in enumerate(ticks):
        while j < ss.size and ss[j] < tick - window - _TICK_SLACK:
            j += 1  # a sample no tick can take any more (a burst)
        if j < ss.size and ss[j] <= tick + window + _TICK_SLACK:
            out[k] = order[j]
            j += 1
    return out


def interpolate_poses(stamps: np.ndarray, poses: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Poses (T, 3) x, y, theta at times `stamps` (T,), evaluated at `query` (Q,) → (Q, 3).

    Linear in x and y, along the shorter arc in theta (result wrapped to [-pi, pi)). Stamps
    may be unsorted; of duplicated stamps the last sample wins. Queries outside the stamps
    hold the first or last pose (no extrapolation).
    """
    s = np.asarray(stamps, dtype=np.float64)
    p = np.asarray(poses, dtype=np.float64)
    q = np.asarray(query, dtype=np.float64)
    if s.ndim != 1 or s.size == 0 or p.shape != (s.size, 3):
        raise ValueError(f"need stamps (T,) with T >= 1 and poses (T, 3), got {s.shape}, {p.shape}")
    order = np.argsort(s, kind="stable")
    s, p = s[order], p[order]
    keep = np.append(s[1:] != s[:-1], True)
    s, p = s[keep], p[keep]
    theta = np.unwrap(p[:, 2])
    cols = [np.interp(q, s, p[:, 0]), np.interp(q, s, p[:, 1]), np.interp(q, s, theta)]
    out = np.stack(cols, axis=-1)
    out[..., 2] = wrap_angle(out[..., 2])
    return out


def covered_ticks(ticks: np.ndarray, stamps: np.ndarray, max_gap: float) -> np.ndarray:
    """Ticks (Q,) with a pose sample within max_gap (a single sample covers every tick)."""
    if stamps.size == 1:
        return np.ones(ticks.size, bool)
    s = np.sort(stamps)
    hi = np.clip(np.searchsorted(s, ticks), 1, s.size - 1)
    nearest = np.minimum(np.abs(ticks - s[hi - 1]), np.abs(s[hi] - ticks))
    return nearest <= max_gap


def true_runs(mask: np.ndarray) -> list[slice]:
    """The maximal runs of True in a 1-D bool mask, as slices."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [slice(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
