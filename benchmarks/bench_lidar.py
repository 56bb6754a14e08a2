"""LiDAR kernel speed on one core: `python benchmarks/bench_lidar.py [--seed N]`.

Scene: a 12 x 12 m arena (4 walls), 6 convex obstacles of 4-6 edges, 10 pedestrians seen as
20 leg circles (r = 0.07 m) and 3 robots (r = 0.2 m); 3 robots x 720 beams, 7 m range.
Reports the median time per call of `raycast` on uniform beam rows (fast path), on shuffled
rows (the arbitrary-angle fallback), of `scan`, and of a brute-force numpy caster defined here.
The kernels are single-threaded (no numba parallelism); the process is pinned to one CPU.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ is None:  # run as a script from a checkout: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import pin_to_one_core, time_call  # noqa: E402

from coopuq.sim.lidar import (  # noqa: E402
    beam_angles,
    polygon_segments,
    raycast,
    rectangle_segments,
    scan,
)

ARENA = 12.0
NUM_BEAMS = 720
MAX_RANGE = 7.0
ROBOT_RADIUS = 0.2
LEG_RADIUS = 0.07


def _convex_polygon(rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
    """A random convex polygon of 4-6 vertices around centre, (K, 2) counter-clockwise."""
    k = int(rng.integers(4, 7))
    phase = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
    radius = rng.uniform(0.5, 1.0)
    return centre + radius * np.column_stack([np.cos(phase), np.sin(phase)])


def build_scene(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(poses (3, 3), segments (S, 2, 2), circles (C, 3)) of a realistic, seeded scene."""
    rng = np.random.default_rng(seed)
    centres: list[np.ndarray] = []
    while len(centres) < 6 + 10 + 3:
        p = rng.uniform(1.0, ARENA - 1.0, 2)
        if all(np.linalg.norm(p - q) > 2.2 for q in centres[:6]) and all(
            np.linalg.norm(p - q) > 0.6 for q in centres[6:]
        ):
            centres.append(p)
    obstacles = [_convex_polygon(rng, c) for c in centres[:6]]
    segments = np.concatenate([rectangle_segments(ARENA, ARENA), polygon_segments(obstacles)])
    peds = np.array(centres[6:16])
    heading = rng.uniform(-np.pi, np.pi, 10)
    side = 0.12 * np.column_stack([-np.sin(heading), np.cos(heading)])
    legs = np.concatenate([peds + side, peds - side])
    robots = np.array(centres[16:])
    circles = np.concatenate(
        [
            np.column_stack([legs, np.full(len(legs), LEG_RADIUS)]),
            np.column_stack([robots, np.full(len(robots), ROBOT_RADIUS)]),
        ]
    )
    poses = np.column_stack([robots, rng.uniform(-np.pi, np.pi, 3)])
    return poses, segments, circles


def numpy_raycast(
    origins: np.ndarray,
    angles: np.ndarray,
    segments: np.ndarray,
    circles: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """Brute-force reference: every beam against every primitive by broadcasting.

    origins (R, 2), angles (R, B), segments (S, 2, 2), circles (C, 3) -> (R, B) float32.
    """
    ux, uy = np.cos(angles)[..., None], np.sin(angles)[..., None]  # (R, B, 1)
    ax = segments[None, None, :, 0, 0] - origins[:, None, None, 0]  # (R, 1, S)
    ay = segments[None, None, :, 0, 1] - origins[:, None, None, 1]
    ex = (segments[:, 1, 0] - segments[:, 0, 0])[None, None]
    ey = (segments[:, 1, 1] - segments[:, 0, 1])[None, None]
    denom = ux * ey - uy * ex  # (R, B, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ax * ey - ay * ex) / denom
        s = (ax * uy - ay * ux) / denom
    t_seg = np.where((denom != 0) & (t >= 0) & (s >= 0) & (s <= 1), t, np.inf)
    dx = circles[None, None, :, 0] - origins[:, None, None, 0]  # (R, 1, C)
    dy = circles[None, None, :, 1] - origins[:, None, None, 1]
    h = dx * dx + dy * dy - circles[None, None, :, 2] ** 2
    b = ux * dx + uy * dy  # (R, B, C)
    disc = b * b - h
    with np.errstate(invalid="ignore", divide="ignore"):
        t_circ = h / (b + np.sqrt(disc))
    t_circ = np.where((h >= 0) & (b > 0) & (disc >= 0), t_circ, np.inf)
    nearest = np.minimum(t_seg.min(axis=2, initial=np.inf), t_circ.min(axis=2, initial=np.inf))
    return np.minimum(nearest, max_range).astype(np.float32)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--calls", type=int, default=5000)
    args = parser.parse_args()
    pinned = pin_to_one_core()

    compile_start = time.perf_counter()
    poses, segments, circles = build_scene(args.seed)
    origins = np.ascontiguousarray(poses[:, :2])
    angles = poses[:, 2:3] + beam_angles(NUM_BEAMS)[None, :]
    first = raycast(origins, angles, segments, circles, MAX_RANGE)
    first_call = time.perf_counter() - compile_start

    perm = np.random.default_rng(args.seed).permutation(NUM_BEAMS)
    shuffled = np.ascontiguousarray(angles[:, perm])
    reference = numpy_raycast(origins, angles, segments, circles, MAX_RANGE)
    fallback = raycast(origins, shuffled, segments, circles, MAX_RANGE)
    err_ref = float(np.abs(first - reference).max())
    err_fallback = float(np.abs(fallback - first[:, perm]).max())

    cases = {
        "raycast, uniform rows (fast path)": (
            lambda: raycast(origins, angles, segments, circles, MAX_RANGE),
            args.calls,
        ),
        "raycast, shuffled rows (fallback)": (
            lambda: raycast(origins, shuffled, segments, circles, MAX_RANGE),
            max(args.calls // 5, 50),
        ),
        "scan (poses -> ranges)": (
            lambda: scan(poses, NUM_BEAMS, segments, circles, MAX_RANGE),
            args.calls,
        ),
        "numpy brute force (reference)": (
            lambda: numpy_raycast(origins, angles, segments, circles, MAX_RANGE),
            max(args.calls // 50, 20),
        ),
    }
    print(
        f"LiDAR benchmark: {len(poses)} robots x {NUM_BEAMS} beams, {len(segments)} segments, "
        f"{len(circles)} circles, range {MAX_RANGE} m; {pinned}"
    )
    print(f"first call (JIT compile or cache load included): {first_call * 1e3:.0f} ms")
    print(f"max |fast - numpy| = {err_ref:.2e} m, max |fast - fallback| = {err_fallback:.2e} m")
    print()
    print(f"| {'path':<36} | {'median us':>10} | {'p90 us':>8} | {'calls/s':>9} | {'scans/s':>9} |")
    print(f"|{'-' * 38}|{'-' * 12}|{'-' * 10}|{'-' * 11}|{'-' * 11}|")
    for name, (fn, calls) in cases.items():
        times = time_call(fn, calls)
        median = statistics.median(times)
        p90 = statistics.quantiles(times, n=10)[-1]
        print(
            f"| {name:<36} | {median * 1e6:>10.1f} | {p90 * 1e6:>8.1f} "
            f"| {1.0 / median:>9.0f} | {len(poses) / median:>9.0f} |"
        )


if __name__ == "__main__":
    main()
