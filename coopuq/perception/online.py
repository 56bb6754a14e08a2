"""Prediction windows over live environment steps: a ring buffer batched over environments.

A policy that runs the predictor at every step needs each robot's window as the step happens.
`OnlineWindows` keeps the last `WindowConfig.history` + 1 steps of E environments of R robots
each and builds the windows with `coopuq.perception.windows.window_inputs`, the function
`WindowDataset` uses on recorded episodes: fed the steps of a recorded episode, it returns the
same arrays, bit for bit (tests/test_perception_online.py).

    buffer = OnlineWindows.for_env(env, WindowConfig(fusion="early"), num_envs=1)
    obs, _ = env.reset(seed=0)
    buffer.push(env.world.scans[None], env.world.robot_pose[None], env.world.active[None])
    w = buffer.windows()  # w["ready"] (E, R): robots whose window is complete
    w = buffer.windows_batched()  # the same arrays, built for every robot at once (faster)

Push the world poses (`env.world.robot_pose`, float64) as a recording stores them; the float32
`pose` observation works too, rounded. Step 0 of an environment is the first push after it was
created or `reset`.

Random draws (the delay between `delay` and `max_delay`, the localisation noise) follow the
recorded windows' order; the generator of robot r's window at step t of environment e is
`np.random.default_rng([seed, e, n, r, t])`, n the number of `reset(e)` calls so far, so a
window depends neither on the other environments nor on when `windows()` is called.
"""

from __future__ import annotations

import numpy as np

from coopuq.perception.config import WindowConfig
from coopuq.perception.grids import Lidar, Track
from coopuq.perception.windows import complete_windows, window_inputs

__all__ = ["OnlineWindows"]


class OnlineWindows:
    """The last steps of E environments × R robots, and the windows they make (see module)."""

    def __init__(
        self,
        cfg: WindowConfig,
        num_envs: int,
        num_robots: int,
        angles: np.ndarray,
        max_range: float,
        robot_radius: float,
        seed: int = 0,
    ):
        if not isinstance(cfg, WindowConfig):
            raise ValueError(f"cfg must be a WindowConfig, got {type(cfg).__name__}")
        for name, value in (("num_envs", num_envs), ("num_robots", num_robots)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.cfg, self.seed = cfg, int(seed)
        self.lidar = Lidar.from_angles(angles, max_range)
        self.robot_radius = float(robot_radius)
        e, r, b = int(num_envs), int(num_robots), len(self.lidar.directions)
        self.length = cfg.history + 1  # steps kept: the oldest one a window reads, and t
        self._scans = np.zeros((e, self.length, r, b), np.float32)
        self._poses = np.zeros((e, self.length, r, 3), np.float64)
        self._active = np.zeros((e, self.length, r), bool)
        self.steps = np.zeros(e, np.int64)  # steps pushed since each environment's reset
        self.episodes = np.zeros(e, np.int64)  # resets of each environment

    @classmethod
    def for_env(cls, env, cfg: WindowConfig, num_envs: int = 1, seed: int = 0) -> OnlineWindows:
        """A buffer for `num_envs` copies of a `coopuq.sim.CoopNavEnv` (after its reset)."""
        c = env.config
        return cls(
            cfg, num_envs, c.num_robots, env.world.beam_angles, c.max_range, c.robot.radius, seed
        )

    @property
    def num_envs(self) -> int:
        return self._scans.shape[0]

    @property
    def num_robots(self) -> int:
        return self._scans.shape[2]

    def reset(self, env_index) -> None:
        """Start new episodes in environment(s) env_index (an int or a sequence of ints)."""
        idx = np.atleast_1d(np.asarray(env_index))
        if idx.dtype.kind not in "iu" or ((idx < 0) | (idx >= self.num_envs)).any():
            raise ValueError(f"env_index must be in [0, {self.num_envs}), got {env_index!r}")
        self.steps[idx] = 0
        self.episodes[idx] += 1
        self._scans[idx], self._poses[idx], self._active[idx] = 0.0, 0.0, False

    def push(self, scans: np.ndarray, poses: np.ndarray, active: np.ndarray, envs=None) -> None:
        """Record one step of every environment: scans (E, R, B) ranges, poses (E, R, 3) world
        poses at which they were taken, active (E, R) bool. With `envs` (a sequence of n
        environment indices) the rows (n, R, ...) are one step of those environments only."""
        e, r, b = self.num_envs, self.num_robots, self._scans.shape[3]
        idx = np.arange(e) if envs is None else np.asarray(envs, dtype=np.int64).reshape(-1)
        if envs is not None and (
            ((idx < 0) | (idx >= e)).any() or len(set(idx.tolist())) < len(idx)
        ):
            raise ValueError(f"envs must be distinct indices in [0, {e}), got {envs!r}")
        n = len(idx)
        scans, poses, active = np.asarray(scans), np.asarray(poses), np.asarray(active)
        for name, value, shape in (
            ("scans", scans, (n, r, b)),
            ("poses", poses, (n, r, 3)),
            ("active", active, (n, r)),
        ):
            if value.shape != shape:
                raise ValueError(f"{name} must have shape {shape}, got {value.shape}")
        if active.dtype != bool:
            raise ValueError(f"active must be bool, got {active.dtype}")
        if not np.isfinite(poses[active]).all():
            raise ValueError("poses of active robots must be finite")
        slot = self.steps[idx] % self.length
        self._scans[idx, slot] = scans
        self._poses[idx, slot] = poses
        self._active[idx, slot] = active
        self.steps[idx] += 1

    def track(self, env_index: int) -> Track:
        """Environment env_index's kept steps, oldest first: step k of the track is step
        steps − len + k of the episode (the latest pushed step is the last)."""
        n = int(self.steps[env_index])
        kept = np.arange(max(n - self.length, 0), n) % self.length
        return Track(
            self._scans[env_index, kept],
            self._poses[env_index, kept],
            self._active[env_index, kept],
            self.robot_radius,
        )

    def windows(self) -> dict[str, np.ndarray]:
        """Every robot's window at its environment's latest step, stacked (E, R, ...): the keys
        of a `WindowDataset` item without the labels (past, poses, index, delay,
        neighbor_past with neighbour windows, neighbor_pose, neighbor_mask), as numpy arrays,
        plus ready (E, R) bool: the robot was active over the last τ steps. Rows that are not
        ready are zeros. index holds (environment, episode, robot, step)."""
        cfg = self.cfg
        e_n, r_n, k, tau, s = self.num_envs, self.num_robots, cfg.max_neighbors, cfg.past, cfg.size
        out = {
            "past": np.zeros((e_n, r_n, tau, s, s), np.float32),
            "poses": np.zeros((e_n, r_n, tau, 3), np.float32),
            "index": np.zeros((e_n, r_n, 4), np.int64),
            "delay": np.zeros((e_n, r_n), np.int64),
        }
        if cfg.with_neighbor_windows:
            out["neighbor_past"] = np.zeros((e_n, r_n, k, tau, s, s), np.float32)
        out["neighbor_pose"] = np.zeros((e_n, r_n, k, 3), np.float32)
        out["neighbor_mask"] = np.zeros((e_n, r_n, k), np.float32)
        out["ready"] = np.zeros((e_n, r_n), bool)
        for env in range(e_n):
            n = int(self.steps[env])
            if n < tau:
                continue
            track = self.track(env)
            t_local, t = len(track.active) - 1, n - 1
            ready = complete_windows(track.active[-tau:], tau)[0]
            for robot in np.flatnonzero(ready):
                rng = np.random.default_rng([self.seed, env, int(self.episodes[env]), robot, t])
                item = window_inputs(track, self.lidar, cfg, int(robot), t_local, rng)
                for key, value in item.items():
                    out[key][env, robot] = value
                out["index"][env, robot] = (env, self.episodes[env], robot, t)
                out["ready"][env, robot] = True
        return out

    def windows_batched(self) -> dict[str, np.ndarray]:
        """`windows()`, bit for bit, built for every robot at once
        (`coopuq.perception.batched_windows`): what a policy calls every step."""
        from coopuq.perception.batched_windows import batched_windows

        return batched_windows(self)
