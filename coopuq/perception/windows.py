"""One prediction window's inputs: what robot i has at step t to forecast from.

For robot i and time t every frame is expressed in the ego frame at t (docs/conventions.md,
"Prediction windows"). Per fusion mode (`WindowConfig.fusion`):

* `none`: the robot's own scans at t − τ + 1 … t.
* `early` (eq. 3–4): neighbours (`neighbours.nearest_neighbours` at the time they sent,
  t − d, d the delay in steps) send their scans; each scan taken at s − d is moved through Γ
  with the sender's pose of that time (plus localisation noise) into the ego frame at t,
  points that hit the ego robot's own body are dropped, and all scans of a frame are
  rasterised together.
* `late` (and `middle`, and `early` with `neighbor_windows`): additionally each neighbour's
  own input window, built the same way in its own frame at t − d (it forecasts from it and
  sends the forecast, which the ego warps), and that frame's noisy pose relative to the ego.

`window_inputs` is the one implementation, used on recorded episodes by
`coopuq.data.windows.WindowDataset` and on live steps by `coopuq.perception.online`. Its random
draws (the delay when `max_delay` is set, then the noise, in a fixed order) all come from the
generator it is given, so a window depends only on the track, the config and that generator.
"""

from __future__ import annotations

import numpy as np

from coopuq.geometry import relative_pose
from coopuq.perception.config import WindowConfig
from coopuq.perception.grids import Lidar, Track, noisy_pose, scan_grids
from coopuq.perception.neighbours import neighbours_of

__all__ = ["complete_windows", "draw_delay", "input_grids", "window_inputs", "window_neighbours"]


def complete_windows(active: np.ndarray, span: int) -> np.ndarray:
    """(T − span + 1, N) bool: row k, column j is True when robot j is active at every step
    k … k + span − 1 (empty when T < span). Recorded windows need span τ + h (t = k + τ − 1),
    live ones τ (the future has not happened)."""
    t_len = active.shape[0]
    if t_len < span:
        return np.zeros((0, active.shape[1]), bool)
    ok = np.ones((t_len - span + 1, active.shape[1]), bool)
    for k in range(span):
        ok &= active[k : k + len(ok)]
    return ok


def draw_delay(cfg: WindowConfig, rng: np.random.Generator) -> int:
    """The window's delay in steps: `delay`, or one draw in [delay, max_delay] when that range
    has more than one value."""
    if cfg.max_delay is not None and cfg.max_delay > cfg.delay:
        return int(rng.integers(cfg.delay, cfg.max_delay + 1))
    return cfg.delay


def window_neighbours(track: Track, cfg: WindowConfig, robot: int, t_sent: int) -> list[int]:
    """The robots `robot` hears from at step t_sent (none before the episode's first step)."""
    if t_sent < 0:
        return []
    return neighbours_of(
        track.poses[t_sent, :, :2],
        track.active[t_sent],
        robot,
        cfg.comm_radius,
        cfg.max_neighbors,
    )


def input_grids(
    track: Track,
    lidar: Lidar,
    cfg: WindowConfig,
    robot: int,
    t: int,
    delay: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(τ, S, S) robot's input grids at t: its own scans, plus its neighbours' for early."""
    sources = [(robot, 0)]
    if cfg.fusion == "early":
        sources += [(j, delay) for j in window_neighbours(track, cfg, robot, t - delay)]
    steps = range(t - cfg.past + 1, t + 1)
    return scan_grids(track, lidar, cfg, robot, t, steps, sources, rng)


def window_inputs(
    track: Track,
    lidar: Lidar,
    cfg: WindowConfig,
    robot: int,
    t: int,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Robot `robot`'s window at step t (active over t − τ + 1 … t), without labels:

    past (τ, S, S) float32 input grids; poses (τ, 3) float32 its own past poses relative to
    its pose at t; delay () int64; neighbor_pose (K, 3) float32 the neighbours' noisy poses at
    t − d in the ego frame and neighbor_mask (K,) float32 (1 for a real neighbour); with
    neighbour windows also neighbor_past (K, τ, S, S) float32, each neighbour's own
    `input_grids` at t − d.
    """
    delay = draw_delay(cfg, rng)
    t_sent = t - delay
    nbrs = window_neighbours(track, cfg, robot, t_sent) if cfg.fusion != "none" else []
    out = {
        "past": input_grids(track, lidar, cfg, robot, t, delay, rng),
        "delay": np.array(delay, np.int64),
    }
    k = cfg.max_neighbors
    if cfg.with_neighbor_windows:
        n_past = np.zeros((k, cfg.past, cfg.size, cfg.size), np.float32)
        for slot, j in enumerate(nbrs):
            # what neighbour j itself would have fed its predictor at the time it sent
            n_past[slot] = input_grids(track, lidar, cfg, j, t_sent, delay, rng)
        out["neighbor_past"] = n_past
    # the own past poses and the neighbours' poses as received, in the ego frame at t, in one
    # call (relative_pose costs ~30 µs a call, whatever its size)
    sent = [noisy_pose(track.poses[t_sent, j], cfg, rng) for j in nbrs]
    own = track.poses[t - cfg.past + 1 : t + 1, robot]
    rel = relative_pose(np.concatenate([own, *(p[None] for p in sent)]), track.poses[t, robot])
    out["poses"] = rel[: cfg.past].astype(np.float32)
    n_pose = np.zeros((k, 3), np.float32)
    n_pose[: len(nbrs)] = rel[cfg.past :]
    n_mask = np.zeros(k, np.float32)
    n_mask[: len(nbrs)] = 1.0
    out["neighbor_pose"], out["neighbor_mask"] = n_pose, n_mask
    return out
