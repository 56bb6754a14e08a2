"""E `CoopNavEnv`s stepped in lockstep, in this process or in worker processes: `VectorEnv`.

    with VectorEnv(load_scenario("train"), num_envs=8, seed=0, workers=2) as envs:
        batch = envs.reset()                       # StepBatch, arrays (E, R, ...)
        batch = envs.step(actions)                 # actions (E, R, 2), robot frame, m/s

Env e is `CoopNavEnv(config, seed=env_seed(seed, e))` (as `ArrayEnv`), a seed drawn from
`np.random.SeedSequence([seed, e])`, and each env resets from its own generator, so the
transitions depend on (config, seed, E) alone, not on the number of workers. With workers=W
each of W processes (the spawn context) owns a contiguous block of envs and talks over a Pipe;
the arrays of a `StepBatch` (coopuq.rl.step_batch) are what travels.

`episode_seeds` (one list per env) fixes the reset seeds of each env's next episodes, in
order, so that evaluation runs the same episodes for every policy (coopuq.rl.evaluate); once
an env's list is used up it resets from its own generator again.

Next-step auto-reset: an env whose robots are all done (`env_done` True in the batch returned)
is reset by the next `step()` instead of stepped, its actions ignored; that batch has
`episode_start` True for its robots. Actions of robots that are not active are ignored too.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import time
import traceback

import numpy as np

from coopuq.checks import describe, is_count
from coopuq.rl.step_batch import BlockRecorder, StepBatch
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.lidar import beam_angles
from coopuq.sim.scenarios import EnvConfig

__all__ = ["ArrayEnv", "EnvBlock", "VectorEnv", "env_seed"]

_JOIN_TIMEOUT_S = 5.0


def env_seed(seed: int, env_index: int) -> int:
    """The seed of env `env_index` of a VectorEnv seeded `seed`: 32 bits of
    `np.random.SeedSequence([seed, env_index])`."""
    return int(np.random.SeedSequence([seed, env_index]).generate_state(1)[0])


class ArrayEnv(CoopNavEnv):
    """A CoopNavEnv that does not build its per-agent observation dicts (`reset` and `step`
    return None for each agent's observation): a vector env reads the world's arrays
    instead (`BlockRecorder`), and the dicts cost about a fifth of a step. Everything else,
    the rewards, events, truncation and the random draws, is CoopNavEnv's own."""

    def _observe_all(self) -> list:
        return [None] * len(self.possible_agents)


class EnvBlock:
    """Envs first … first + count − 1 of a VectorEnv, stepped one after the other (what one
    worker, or the VectorEnv itself with workers=0, owns)."""

    def __init__(
        self,
        config: EnvConfig,
        seed: int,
        first: int,
        count: int,
        episode_seeds: list[list[int]] | None = None,
    ):
        self.config = config
        seeds = [env_seed(seed, e) for e in range(first, first + count)]
        self.envs = [ArrayEnv(config, seed=s) for s in seeds]
        # per env, the reset seeds of its next episodes (consumed in order), then its generator
        self.episode_seeds = [list(q) for q in episode_seeds] if episode_seeds else None
        self.recorder = BlockRecorder(count, config.num_robots, config.num_beams)
        self.needs_reset = np.ones(count, bool)

    def _batch(self) -> StepBatch:
        batch = self.recorder.batch(self.config.comm_radius, self.config.max_neighbors)
        self.needs_reset = batch.env_done.copy()
        return batch

    def _reset(self, j: int) -> None:
        queue = self.episode_seeds[j] if self.episode_seeds else None
        self.envs[j].reset(seed=queue.pop(0) if queue else None)
        self.recorder.record_reset(j, self.envs[j].world)

    def reset(self) -> StepBatch:
        for j in range(len(self.envs)):
            self._reset(j)
        return self._batch()

    def step(self, actions: np.ndarray, hold: np.ndarray | None = None) -> StepBatch:
        """actions (count, R, 2); rows of robots that are not running are not read. Envs with
        `hold` (count,) True are neither stepped nor reset: their rows stay as they were."""
        for j, env in enumerate(self.envs):
            if hold is not None and hold[j]:
                continue
            if self.needs_reset[j]:
                self._reset(j)
                continue
            names = env.possible_agents
            acts = {a: actions[j, names.index(a)] for a in env.agents}
            self.recorder.record_step(j, env, *env.step(acts)[1:])
        return self._batch()


def _serve(conn, config: EnvConfig, seed: int, first: int, count: int, episode_seeds) -> None:
    """A worker's loop: ("reset", None) / ("step", actions) → ("ok", StepBatch); ("close", None)
    ends it. An exception is sent back as ("error", text) and ends it too."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    code = 0
    try:
        block = EnvBlock(config, seed, first, count, episode_seeds)
        while True:
            command, data = conn.recv()
            if command == "close":
                break
            conn.send(("ok", block.reset() if command == "reset" else block.step(*data)))
    except EOFError:  # the parent went away
        pass
    except Exception as error:  # noqa: BLE001 - every failure goes back to the parent
        code = 1
        try:
            conn.send(("error", f"{type(error).__name__}: {error}\n{traceback.format_exc()}"))
        except (BrokenPipeError, EOFError, OSError):
            pass
    finally:
        conn.close()
    # nothing of a worker's needs flushing: skip the interpreter's teardown of its modules,
    # which takes longer than its whole shutdown otherwise (about 0.3 s here)
    os._exit(code)


def _check_args(config, num_envs, seed, workers) -> None:
    if not isinstance(config, EnvConfig):
        raise ValueError(f"env_config must be an EnvConfig, got {type(config).__name__}")
    if not (is_count(num_envs) and num_envs >= 1):
        raise ValueError(f"num_envs must be an integer >= 1, got {describe(num_envs)}")
    if not (is_count(seed) and seed >= 0):
        raise ValueError(f"seed must be an integer >= 0, got {describe(seed)}")
    if not (is_count(workers) and 0 <= workers <= num_envs):
        raise ValueError(
            f"workers must be an integer in [0, num_envs={num_envs}], got {describe(workers)}"
        )


class VectorEnv:
    """E environments in lockstep (see module docstring). Close it (or use `with`)."""

    def __init__(
        self,
        env_config: EnvConfig,
        num_envs: int,
        seed: int,
        workers: int = 0,
        episode_seeds: list[list[int]] | None = None,
    ):
        _check_args(env_config, num_envs, seed, workers)
        if episode_seeds is not None and len(episode_seeds) != num_envs:
            raise ValueError(
                f"episode_seeds must hold one list per env ({num_envs}), got {len(episode_seeds)}"
            )
        self.config, self.seed, self.workers = env_config, int(seed), int(workers)
        self.num_envs, self.num_robots = int(num_envs), env_config.num_robots
        self.beam_angles = beam_angles(env_config.num_beams)
        self._active: np.ndarray | None = None  # who may act on the last batch
        self._local: EnvBlock | None = None
        self._conns: list = []
        self._procs: list = []
        self._blocks = [
            (int(b[0]), len(b)) for b in np.array_split(np.arange(num_envs), max(workers, 1))
        ]
        if workers == 0:
            self._local = EnvBlock(env_config, self.seed, 0, self.num_envs, episode_seeds)
            return
        ctx = mp.get_context("spawn")
        try:
            for first, count in self._blocks:
                parent, child = ctx.Pipe()
                proc = ctx.Process(
                    target=_serve,
                    args=(
                        child,
                        env_config,
                        self.seed,
                        first,
                        count,
                        episode_seeds[first : first + count] if episode_seeds else None,
                    ),
                    name=f"coopuq-env-{first}-{first + count - 1}",
                    daemon=True,
                )
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
        except BaseException:
            self.close()
            raise

    # -- the API -----------------------------------------------------------------------------
    def local_env(self, index: int):
        """Env `index` itself (a CoopNavEnv), for reading its world between steps (rendering
        an episode); only with workers=0, where the envs live in this process."""
        if self._local is None:
            raise ValueError("local_env needs workers=0: the envs live in worker processes")
        return self._local.envs[index]

    def reset(self) -> StepBatch:
        """Reset every env (a new episode from each env's own generator)."""
        return self._run("reset", None)

    def step(self, actions, hold=None) -> StepBatch:
        """Step every env with actions (E, R, 2); envs done after the last call are reset.
        hold (E,) bool: envs left as they are this call (neither stepped nor reset; their rows
        of the batch are those of their last step), for k world steps per decision
        (coopuq.rl.decisions)."""
        if self._active is None:
            raise RuntimeError("call reset() before step()")
        if hold is not None:
            hold = np.asarray(hold)
            if hold.shape != (self.num_envs,) or hold.dtype != bool:
                raise ValueError(f"hold must be a bool array of shape ({self.num_envs},)")
        return self._run("step", self._check_actions(actions), hold)

    def close(self) -> None:
        """Stop the workers (idempotent; also on errors and interrupts)."""
        conns, procs = self._conns, self._procs
        self._conns, self._procs = [], []
        for conn in conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, EOFError, OSError):
                pass
        deadline = time.monotonic() + _JOIN_TIMEOUT_S
        for conn, proc in zip(conns, procs, strict=True):
            # a worker interrupted mid-step may be blocked sending its batch: read it away
            while proc.is_alive() and time.monotonic() < deadline:
                try:
                    if conn.poll(0.05):
                        conn.recv()
                except (EOFError, OSError):
                    break
            proc.join(max(deadline - time.monotonic(), 0.0))
            if proc.is_alive():
                proc.terminate()
                proc.join(_JOIN_TIMEOUT_S)
        for conn in conns:
            conn.close()
        self._local = None
        self._active = None

    def __enter__(self) -> VectorEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        if getattr(self, "_procs", None):
            self.close()

    # -- internals ------------------------------------------------------------------------------
    def _check_actions(self, actions) -> np.ndarray:
        shape = (self.num_envs, self.num_robots, 2)
        raw = np.asarray(actions)
        if raw.shape != shape:
            raise ValueError(f"actions must have shape {shape} (E, R, vx vy), got {raw.shape}")
        if raw.dtype.kind not in "iuf":
            raise ValueError(f"actions must be real numbers, got dtype {raw.dtype}")
        raw = raw.astype(np.float64)
        bad = self._active & ~np.isfinite(raw).all(-1)
        if bad.any():
            e, r = (int(v) for v in np.argwhere(bad)[0])
            raise ValueError(f"actions[{e}, {r}] (an active robot) is not finite: {raw[e, r]}")
        return raw

    def _run(self, command: str, actions: np.ndarray | None, hold=None) -> StepBatch:
        if self._local is None and not self._conns:
            raise RuntimeError("the VectorEnv is closed")
        try:
            if self._local is not None:
                batch = (
                    self._local.reset() if command == "reset" else self._local.step(actions, hold)
                )
            else:
                batch = StepBatch.concatenate(self._exchange(command, actions, hold))
        except BaseException:
            self.close()
            raise
        self._active = batch.active
        return batch

    def _exchange(self, command: str, actions: np.ndarray | None, hold=None) -> list[StepBatch]:
        for conn, (first, count) in zip(self._conns, self._blocks, strict=True):
            part = None
            if actions is not None:
                block_hold = None if hold is None else hold[first : first + count]
                part = (actions[first : first + count], block_hold)
            conn.send((command, part))
        parts = []
        for w, (conn, proc) in enumerate(zip(self._conns, self._procs, strict=True)):
            try:
                status, payload = conn.recv()
            except (EOFError, OSError):
                proc.join(_JOIN_TIMEOUT_S)
                raise RuntimeError(
                    f"environment worker {w} exited unexpectedly (exit code {proc.exitcode})"
                ) from None
            if status == "error":
                first, count = self._blocks[w]
                head, _, trace = payload.partition("\n")
                raise RuntimeError(
                    f"environment worker {w} (envs {first}..{first + count - 1}) failed: {head}"
                ) from _WorkerTraceback(trace)
            parts.append(payload)
        return parts


class _WorkerTraceback(Exception):
    """The traceback a worker sent, chained under the one-line error."""
