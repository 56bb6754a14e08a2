"""`viewer=foxglove` (job=episodes, and job=navigate of NavMesh or ORCA): the running episodes
streamed to the Foxglove app (options: the `live` node).

The policy is wrapped: each step, before the world moves, the view sends the world, every
robot's scan and pose and the command the policy chose (`coopuq.data.foxglove_live`), and with
`live.forecast=true` each ready robot's forecast and uncertainty as one h-field
foxglove.Grid each (the cached predictor of `fusion`, trained if missing, over the live
windows of `coopuq.perception.online`, with no delay and no noise), then waits for the step's
real time (`pace=realtime`) or goes on at once (`pace=fast`). The server stops when the
episodes end, on an error and on Ctrl-C.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from foxglove_schemas_protobuf.Grid_pb2 import Grid

from coopuq import checks
from coopuq.data.export_mcap import grid_message, timestamp
from coopuq.data.forecast_mcap import horizon_fields

if TYPE_CHECKING:
    from coopuq.data.foxglove_live import LiveView
    from coopuq.jobs.config import RunConfig

PACES = ("realtime", "fast")


@dataclass(frozen=True)
class LiveConfig:
    """How `viewer=foxglove` serves (node `live`)."""

    host: str = "127.0.0.1"  # the loopback address: nothing outside this machine can connect
    port: int = 8765  # Foxglove's default; 0 picks a free one (printed)
    pace: str = "realtime"  # realtime: one step per dt; fast: as fast as it runs
    wait_s: float = 0.0  # wait this long for the app to connect before the first episode
    forecast: bool = False  # also stream forecasts and uncertainty (the predictor of `fusion`)

    def __post_init__(self):
        if not isinstance(self.host, str) or not self.host:
            raise ValueError(f"live.host must be an address, got {self.host!r}")
        checks.integer("live.port", self.port, minimum=0, maximum=65535)
        checks.choice("live.pace", self.pace, PACES)
        checks.number("live.wait_s", self.wait_s)
        if self.wait_s > 3600:
            raise ValueError(f"live.wait_s must be <= 3600 s, got {self.wait_s}")
        checks.flag("live.forecast", self.forecast)


def forecast_topics(num_robots: int) -> dict:
    """{topic: message class} of `live.forecast`'s grids, one pair per robot."""
    return {f"/robot_{i}/{q}": Grid for i in range(num_robots) for q in ("forecast", "uncertainty")}


class _Forecaster:
    """Each ready robot's forecast at the live step (see the module docstring)."""

    def __init__(self, cfg: RunConfig, env) -> None:
        from coopuq.jobs.forecast import SHOWN_AGGREGATE, load_model
        from coopuq.jobs.predict import window_config
        from coopuq.perception.online import OnlineWindows

        mode = cfg.fusion.mode
        aggregate = SHOWN_AGGREGATE[mode]
        self.model, _ = load_model(cfg, aggregate)
        window = dataclasses.replace(
            window_config(cfg, mode, aggregate, "fused_scans"),
            delay=0,
            max_delay=None,
            pose_noise=0.0,
            heading_noise=0.0,
        )
        self.window, self.samples, self.seed = window, cfg.eval.samples, cfg.seed
        self.buffer = OnlineWindows.for_env(env, window, num_envs=1, seed=cfg.seed)
        self.fields = horizon_fields(window.future)

    def reset(self) -> None:
        self.buffer.reset(0)

    @torch.inference_mode()
    def messages(self, env, ns: int) -> list[tuple[str, object]]:
        w = env.world
        self.buffer.push(w.scans[None], w.robot_pose[None], w.active[None])
        win = self.buffer.windows()
        robots = np.flatnonzero(win.pop("ready")[0])
        if robots.size == 0:
            return []
        batch = {k: torch.from_numpy(v[0, robots]) for k, v in win.items() if k != "index"}
        out = self.model(batch, samples=self.samples)
        stamp, res = timestamp(ns), self.window.resolution
        msgs = []
        for row, i in enumerate(robots.tolist()):
            for q, key in (("forecast", "pred"), ("uncertainty", "uncertainty")):
                grid = grid_message(out[key][row].numpy(), self.fields, res, i, stamp)
                msgs.append((f"/robot_{i}/{q}", grid))
        return msgs


class LivePolicy:
    """`policy` with every step shown in the view before the world moves, at the chosen pace."""

    def __init__(self, policy, view: LiveView, cfg: LiveConfig, dt: float, forecaster=None):
        self.policy, self.view, self.cfg, self.dt = policy, view, cfg, dt
        self.forecaster = forecaster
        self._next = 0.0

    def reset(self, env) -> None:
        if hasattr(self.policy, "reset"):
            self.policy.reset(env)
        self.view.new_episode(env)
        if self.forecaster is not None:
            self.forecaster.reset()
        self._next = time.monotonic()

    def __call__(self, env) -> dict:
        actions = self.policy(env)
        commands = np.zeros((env.config.num_robots, 2))
        for i, agent in enumerate(env.possible_agents):
            if agent in actions:
                commands[i] = np.asarray(actions[agent], np.float64)[:2]
        self._next = _show(self, env, commands, self._next)
        return actions


def _show(live, env, commands: np.ndarray, due: float) -> float:
    """Publish env's step with `commands` (N, 2), clipped to the speed the env allows, and
    the forecasts of `live.forecaster`; at realtime pace wait until `due` + dt. The next due."""
    commands = np.array(commands, np.float64)
    speed = np.linalg.norm(commands, axis=1, keepdims=True)
    limit = env.config.robot.max_speed  # the env clips faster commands to this speed
    commands *= np.minimum(1.0, limit / np.maximum(speed, 1e-12))
    ns = time.time_ns()
    extra = live.forecaster.messages(env, ns) if live.forecaster is not None else []
    live.view.publish(env, commands, extra, ns)
    if live.cfg.pace != "realtime":
        return due
    due += live.dt
    time.sleep(max(0.0, due - time.monotonic()))
    return due


def start(cfg: RunConfig, env, policy) -> tuple[LivePolicy, LiveView]:
    """The view's server (a one-line error if the extra is missing or the port taken) and the
    wrapped policy; waits up to `live.wait_s` for the app to connect."""
    from coopuq.data.foxglove_live import LiveView

    live = cfg.live
    n = env.config.num_robots
    extra = forecast_topics(n) if live.forecast else None
    view = LiveView(n, live.host, live.port, extra)  # before any predictor trains
    try:
        forecaster = None
        if live.forecast:
            env.reset(seed=cfg.seed)  # the buffer reads the world's beams; episodes reset again
            forecaster = _Forecaster(cfg, env)
    except BaseException:
        view.close()
        raise
    print(f"foxglove: serving on {view.url} (Foxglove: Open connection -> Foxglove WebSocket)")
    if live.wait_s > 0 and not view.wait_for_client(live.wait_s):
        print(f"foxglove: no client within {live.wait_s:g} s; streaming anyway")
    return LivePolicy(policy, view, live, env.config.dt, forecaster), view


class LiveHook:
    """A trained policy's evaluation seen live: coopuq.rl.evaluate.policy_episodes calls it
    with env 0 before each world step (the commands (N, 2) in the robots' frames)."""

    def __init__(self, view: LiveView, cfg: LiveConfig, dt: float, forecaster=None):
        self.view, self.cfg, self.dt, self.forecaster = view, cfg, dt, forecaster
        self._next = time.monotonic()

    def __call__(self, env, commands: np.ndarray, new_episode: bool) -> None:
        if new_episode:
            self.view.new_episode(env)
            if self.forecaster is not None:
                self.forecaster.reset()
            self._next = time.monotonic()
        self._next = _show(self, env, commands, self._next)


def start_hook(cfg: RunConfig, env_cfg) -> tuple[LiveHook, LiveView]:
    """`start` for a trained policy's batched evaluation: the server, and the hook that shows
    env 0's world steps (an env of `env_cfg` is made here only to set up the forecasts)."""
    from coopuq.sim.env import CoopNavEnv

    env = CoopNavEnv(env_cfg)
    live, view = start(cfg, env, policy=None)
    return LiveHook(view, cfg.live, env_cfg.dt, live.forecaster), view


def watch(cfg: RunConfig, env, policy) -> tuple:
    """(what acts, its reset, the view or None): `policy` itself unless `viewer=foxglove`."""
    if cfg.viewer != "foxglove":
        return policy, getattr(policy, "reset", None), None
    live, view = start(cfg, env, policy)
    return live, live.reset, view
