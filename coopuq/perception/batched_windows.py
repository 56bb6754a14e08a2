"""Every live window of an `OnlineWindows` buffer at once: the batched twin of `windows()`.

`OnlineWindows.windows()` builds one window at a time (`window_inputs`: a few numpy calls and
one `ogm.rasterize_scans` per grid set), about 0.3 ms a window. `batched_windows` builds the
same arrays for all E × R robots with one neighbour query per kind of grid set, one
`relative_pose` per kind of pose and one `rasterize_scans` call for every scan of every window
(the ego's τ frames and, with neighbour windows, each neighbour's own τ frames), and returns
exactly what `windows()` returns, bit for bit (tests/test_rl_observations.py compares them on
live steps for none, early and late, with a delay, a drawn delay and localisation noise).

A "grid set" (job) is τ frames of one robot g in its frame at a reference step: the ego's own
(g = i at t) or a neighbour's window (g = j at t − d). Its scans are those `scan_grids` would
place; the random draws of each window (the delay, then three normals per noisy scan and per
shared pose, in `window_inputs`' order) come from the window's own generator,
`default_rng([seed, env, episode, robot, t])`, drawn in one call per window.
"""

from __future__ import annotations

import numpy as np

from coopuq.geometry import relative_pose
from coopuq.ogm import rasterize_scans
from coopuq.perception.neighbours import nearest_neighbours
from coopuq.perception.windows import draw_delay

__all__ = ["batched_windows"]


def _neighbours_at(buf, env, robot, step, cfg):
    """Each row's neighbours at `step` (W,) (none where step < 0): (W, K) robots, mask."""
    slot = np.maximum(step, 0) % buf.length
    order, picked = nearest_neighbours(
        buf._poses[env, slot, :, :2], buf._active[env, slot], cfg.comm_radius, cfg.max_neighbors
    )
    rows = np.arange(len(env))
    return order[rows, robot], picked[rows, robot] & (step >= 0)[:, None]


def _noise_rows(keys: np.ndarray, window: np.ndarray, rngs, num_windows: int) -> np.ndarray:
    """(n, 3) standard normals for n noisy items, each window's drawn in one call in key
    order (the order `window_inputs` draws them one by one)."""
    order = np.lexsort(keys[::-1])
    counts = np.bincount(window, minlength=num_windows)
    draws = [rngs[w].normal(0.0, 1.0, (counts[w], 3)) for w in range(num_windows) if counts[w]]
    z = np.zeros((len(window), 3))
    if draws:
        z[order] = np.concatenate(draws)  # sorted by window first, so the blocks line up
    return z


def _outputs(frames: np.ndarray, buf) -> dict[str, np.ndarray]:
    """The arrays of `windows()`, zero but for the grids, views of frames (rows · τ, S, S)."""
    cfg = buf.cfg
    e_n, r_n, k, tau, size = buf.num_envs, buf.num_robots, cfg.max_neighbors, cfg.past, cfg.size
    egos = e_n * r_n * tau
    out = {
        "past": frames[:egos].reshape(e_n, r_n, tau, size, size),
        "poses": np.zeros((e_n, r_n, tau, 3), np.float32),
        "index": np.zeros((e_n, r_n, 4), np.int64),
        "delay": np.zeros((e_n, r_n), np.int64),
    }
    if cfg.with_neighbor_windows:
        out["neighbor_past"] = frames[egos:].reshape(e_n, r_n, k, tau, size, size)
    out["neighbor_pose"] = np.zeros((e_n, r_n, k, 3), np.float32)
    out["neighbor_mask"] = np.zeros((e_n, r_n, k), np.float32)
    out["ready"] = np.zeros((e_n, r_n), bool)
    return out


def batched_windows(buf) -> dict[str, np.ndarray]:
    """`buf.windows()` (an `OnlineWindows`), computed for every robot at once."""
    cfg, length = buf.cfg, buf.length
    e_n, r_n, k, tau, size = buf.num_envs, buf.num_robots, cfg.max_neighbors, cfg.past, cfg.size
    neighbour_windows = cfg.with_neighbor_windows
    # every grid set is rasterised straight into its row: the ego's (E, R, τ) frames, then the
    # neighbours' (E, R, K, τ); rows of robots that are not ready stay zero
    n_rows = e_n * r_n * (1 + (k if neighbour_windows else 0))

    # -- the ready windows, one row each ---------------------------------------------------------
    last = buf.steps - 1
    past_steps = last[:, None] - np.arange(tau)[::-1]  # (E, τ)
    ready = (buf.steps >= tau)[:, None] & buf._active[
        np.arange(e_n)[:, None], np.maximum(past_steps, 0) % length
    ].all(axis=1)
    env, robot = np.nonzero(ready)
    n_win = len(env)
    if n_win == 0:
        return _outputs(np.zeros((n_rows * tau, size, size), np.float32), buf)
    t = last[env]
    noisy = cfg.pose_noise != 0 or cfg.heading_noise != 0
    drawn = cfg.max_delay is not None and cfg.max_delay > cfg.delay
    rngs = []
    if noisy or drawn:
        episodes = buf.episodes[env]
        rngs = [
            np.random.default_rng([buf.seed, int(e), int(n), int(i), int(s)])
            for e, n, i, s in zip(env, episodes, robot, t, strict=True)
        ]
    delay = np.array([draw_delay(cfg, g) for g in rngs] if drawn else [cfg.delay] * n_win)
    delay = delay.astype(np.int64)
    t_sent = t - delay
    if cfg.fusion != "none":
        nbr, nbr_ok = _neighbours_at(buf, env, robot, t_sent, cfg)
    else:
        nbr, nbr_ok = np.zeros((n_win, k), np.int64), np.zeros((n_win, k), bool)

    # -- grid sets: the ego's (phase 0), then each present neighbour's (phase 1 + slot) --------
    job_win, job_slot = np.arange(n_win), np.full(n_win, -1)
    job_row = env * r_n + robot  # where its frames go (see n_rows)
    if neighbour_windows:
        w_idx, s_idx = np.nonzero(nbr_ok)
        job_win, job_slot = np.concatenate([job_win, w_idx]), np.concatenate([job_slot, s_idx])
        job_row = np.concatenate([job_row, e_n * r_n + job_row[w_idx] * k + s_idx])
    n_jobs = len(job_win)
    j_env, j_delay = env[job_win], delay[job_win]
    j_ego = np.where(job_slot < 0, robot[job_win], nbr[job_win, np.maximum(job_slot, 0)])
    j_ref = np.where(job_slot < 0, t[job_win], t_sent[job_win])
    sources = j_ego[:, None]  # (J, 1 + K') robots, lag 0 for the own scans, d for the others
    src_ok = np.ones((n_jobs, 1), bool)
    if cfg.fusion == "early":
        early, early_ok = _neighbours_at(buf, j_env, j_ego, j_ref - j_delay, cfg)
        sources = np.concatenate([sources, early], axis=1)
        src_ok = np.concatenate([src_ok, early_ok], axis=1)
    n_src = sources.shape[1]
    lag = np.where(np.arange(n_src) == 0, 0, j_delay[:, None])  # (J, 1 + K')
    frame_step = j_ref[:, None] - tau + 1 + np.arange(tau)  # (J, τ)
    taken = frame_step[:, :, None] - lag[:, None, :]  # (J, τ, 1 + K')
    src = np.broadcast_to(sources[:, None, :], taken.shape)
    slot_taken = np.maximum(taken, 0) % length
    j_env3 = np.broadcast_to(j_env[:, None, None], taken.shape)
    use = src_ok[:, None, :] & (taken >= 0) & buf._active[j_env3, slot_taken, src]
    c_job, c_frame, c_src = np.nonzero(use)
    c_env, c_robot, c_slot = j_env[c_job], src[use], slot_taken[use]
    c_ego = j_ego[c_job]
    sent = buf._poses[c_env, c_slot, c_robot]

    # -- the shared poses (own past poses need no draw) -----------------------------------------
    p_win, p_slot = np.nonzero(nbr_ok)
    shared = buf._poses[env[p_win], t_sent[p_win] % length, nbr[p_win, p_slot]]
    if noisy:
        scan_noisy = c_src > 0
        keys = np.concatenate(
            [
                np.stack([job_win[c_job], job_slot[c_job] + 1, c_frame, c_src])[:, scan_noisy],
                np.stack([p_win, np.full_like(p_win, k + 1), p_slot, np.zeros_like(p_win)]),
            ],
            axis=1,
        )
        z = _noise_rows(keys, keys[0], rngs, n_win)
        sigma = (cfg.pose_noise, cfg.pose_noise, cfg.heading_noise)
        n_scan = int(scan_noisy.sum())
        sent = sent.copy()
        sent[scan_noisy] = sent[scan_noisy] + z[:n_scan] * sigma
        shared = shared + z[n_scan:] * sigma

    # -- one rasterisation for every scan of every grid set ------------------------------------
    ref_pose = buf._poses[c_env, j_ref[c_job] % length, c_ego]
    moves = relative_pose(sent, ref_pose)
    body = relative_pose(buf._poses[c_env, c_slot, c_ego], ref_pose)[:, :2]
    radius = np.where(c_robot != c_ego, buf.robot_radius + cfg.resolution, 0.0)
    frames = rasterize_scans(
        buf._scans[c_env, c_slot, c_robot],
        buf.lidar.directions,
        buf.lidar.max_range,
        moves,
        job_row[c_job] * tau + c_frame,
        n_rows * tau,
        body,
        radius,
        size,
        cfg.resolution,
    )

    # -- the window rows ------------------------------------------------------------------------
    out = _outputs(frames, buf)
    here = buf._poses[env, t % length, robot]
    own = buf._poses[env[:, None], (t[:, None] - tau + 1 + np.arange(tau)) % length, robot[:, None]]
    out["poses"][env, robot] = relative_pose(own, here[:, None]).astype(np.float32)
    out["delay"][env, robot] = delay
    out["index"][env, robot] = np.stack([env, buf.episodes[env], robot, t], axis=1)
    out["ready"][env, robot] = True
    if len(p_win):
        rel = relative_pose(shared, here[p_win]).astype(np.float32)
        out["neighbor_pose"][env[p_win], robot[p_win], p_slot] = rel
        out["neighbor_mask"][env[p_win], robot[p_win], p_slot] = 1.0
    return out
