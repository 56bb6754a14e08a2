"""Occupancy-grid kernel speed on one core: `python benchmarks/bench_ogm.py [--seed N]`.

Scene: the 12 x 12 m "office" training layout (4 walls, 8 obstacles), 10 pedestrians seen as
20 leg circles (r = 0.07 m) and 4 robots (r = 0.2 m), 720-beam scans with a 7 m range; the ego
robot's ground truth holds 23 circles per frame (the legs and the 3 other robots).
Reports the median time per call, after warm-up, of:
- `rasterize` of an early-fusion past window: 5 frames x 2160 points (the ego robot and 2
  neighbours x 720 beams, moved into the ego frame by Γ), with the validity mask;
- `warp_grid` of a neighbour's (5, 64, 64) forecast into the ego frame, the neighbour 1.7 m
  away and turned by 0.9 rad (bilinear and nearest);
- `GroundTruthRasterizer` for the 5 future frames of a window, 23 circles per frame, all in
  the ego frame at the window's current time (circles given as a list of per-frame arrays, and
  as one (F, C, 3) array), and for 5 frames each in its own ego pose.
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

from coopuq.geometry import transform_points  # noqa: E402
from coopuq.ogm import GroundTruthRasterizer, rasterize, scan_to_points, warp_grid  # noqa: E402
from coopuq.sim.layouts import layout_segments, point_clearance, training_layout  # noqa: E402
from coopuq.sim.lidar import beam_angles, scan  # noqa: E402

FRAMES = 5
ROBOTS = 4
FUSED = 3  # robots whose scans an early-fusion window holds
PEDESTRIANS = 10
NUM_BEAMS = 720
MAX_RANGE = 7.0
ROBOT_RADIUS = 0.2
LEG_RADIUS = 0.07


def build_window(seed: int) -> dict[str, object]:
    """A seeded window: robot poses (F, R, 3), per-frame circles (F, C, 3), scans and layout."""
    rng = np.random.default_rng(seed)
    layout = training_layout("office")

    def free_points(n: int, clearance: float) -> np.ndarray:
        found: list[np.ndarray] = []
        while len(found) < n:
            p = rng.uniform(0.5, layout.width - 0.5, (1, 2))
            if point_clearance(layout, p)[0] > clearance:
                found.append(p[0])
        return np.array(found)

    start = free_points(ROBOTS, 0.5)
    heading = rng.uniform(-np.pi, np.pi, ROBOTS)
    steps = np.arange(FRAMES)[:, None, None] * 0.08  # ~0.8 m/s at 10 Hz
    xy = start[None] + steps * np.stack([np.cos(heading), np.sin(heading)], axis=-1)[None]
    poses = np.concatenate([xy, np.broadcast_to(heading, (FRAMES, ROBOTS))[..., None]], axis=-1)

    peds = free_points(PEDESTRIANS, 0.4)
    walk = rng.uniform(-np.pi, np.pi, PEDESTRIANS)
    circles = []
    for f in range(FRAMES):
        centre = peds + 0.1 * f * np.column_stack([np.cos(walk), np.sin(walk)])
        side = 0.12 * np.column_stack([-np.sin(walk), np.cos(walk)])
        legs = np.concatenate([centre + side, centre - side])
        frame = np.concatenate(
            [
                np.column_stack([legs, np.full(len(legs), LEG_RADIUS)]),
                np.column_stack([poses[f, :, :2], np.full(ROBOTS, ROBOT_RADIUS)]),
            ]
        )
        circles.append(frame)
    segments = layout_segments(layout)
    ranges = np.stack([scan(poses[f], NUM_BEAMS, segments, circles[f]) for f in range(FRAMES)])
    return {"layout": layout, "poses": poses, "circles": np.stack(circles), "ranges": ranges}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--calls", type=int, default=3000)
    args = parser.parse_args()
    pinned = pin_to_one_core()

    window = build_window(args.seed)
    layout, poses = window["layout"], window["poses"]
    circles, ranges = window["circles"], window["ranges"]
    ego = poses[-1, 0]  # the ego robot's pose at the window's current time

    # Early fusion: every robot's scan at every past frame, in the ego frame (F, R * B, 2).
    points, valid = scan_to_points(ranges[:, :FUSED], beam_angles(NUM_BEAMS), MAX_RANGE)
    ego_points = transform_points(points, poses[:, :FUSED], ego).reshape(FRAMES, -1, 2)
    ego_valid = valid.reshape(FRAMES, -1)

    rng = np.random.default_rng(args.seed)
    forecast = rng.random((FRAMES, 64, 64)).astype(np.float32)
    neighbour = ego + np.array([1.5, 0.8, 0.9])

    compile_start = time.perf_counter()
    gt = GroundTruthRasterizer(layout.width, layout.height, layout.obstacles)
    ego_poses = np.broadcast_to(ego, (FRAMES, 3)).copy()  # a window: one frame for all
    moving_poses = np.ascontiguousarray(poses[:, 0])  # each frame in its own pose
    # Ground truth of the ego robot: the other robots' disks, not its own.
    others = np.ascontiguousarray(np.delete(circles, 2 * PEDESTRIANS, axis=1))
    others_list = list(others)
    grids = gt(ego_poses, others_list)
    rasterize(ego_points, mask=ego_valid)
    _, covered = warp_grid(forecast, neighbour, ego)
    first_call = time.perf_counter() - compile_start

    cases = {
        f"rasterize {FRAMES} x {ego_points.shape[1]} points": lambda: rasterize(
            ego_points, mask=ego_valid
        ),
        f"warp_grid ({FRAMES}, 64, 64), order=1": lambda: warp_grid(forecast, neighbour, ego),
        f"warp_grid ({FRAMES}, 64, 64), order=0": lambda: warp_grid(
            forecast, neighbour, ego, order=0
        ),
        f"ground truth {FRAMES} frames, list": lambda: gt(ego_poses, others_list),
        f"ground truth {FRAMES} frames, array": lambda: gt(ego_poses, others),
        f"ground truth {FRAMES} distinct poses": lambda: gt(moving_poses, others),
    }
    print(
        f"OGM benchmark: layout {layout.name!r} {layout.width:g} x {layout.height:g} m, "
        f"{len(layout.obstacles)} obstacles, {others.shape[1]} circles per frame, "
        f"{FRAMES} frames; {pinned}"
    )
    print(f"first calls (JIT compile or cache load included): {first_call * 1e3:.0f} ms")
    print(
        f"ground-truth occupancy: {grids.mean():.1%} of cells; "
        f"valid returns: {ego_valid.mean():.1%} of beams; warp coverage {covered.mean():.1%}"
    )
    print()
    print(f"| {'call':<36} | {'median us':>10} | {'p90 us':>8} | {'calls/s':>9} |")
    print(f"|{'-' * 38}|{'-' * 12}|{'-' * 10}|{'-' * 11}|")
    for name, fn in cases.items():
        times = time_call(fn, args.calls)
        median = statistics.median(times)
        p90 = statistics.quantiles(times, n=10)[-1]
        print(f"| {name:<36} | {median * 1e6:>10.1f} | {p90 * 1e6:>8.1f} | {1.0 / median:>9.0f} |")


if __name__ == "__main__":
    main()
