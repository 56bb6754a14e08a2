"""A decision every k world steps: `DecisionStepper`, `decision_env`.

The world and the LiDAR run at 10 Hz (dt = 0.1 s); the policy acts every k world steps and
holds its action in between (the authors' Unity world steps at 0.2 s, k = 2; CrowdNav decides
every 0.25 s). Every world step's scans go into the observation's 10 Hz window buffer, so the
predictor still forecasts from a 10 Hz window, once per decision.

One decision of the E environments (`DecisionStepper.step`):

* an env whose robots were all done at the previous decision is reset, and that is all it does
  in this decision (held for the rest of it): episodes start on a decision, and no action of
  an old episode moves a new one;
* every other env takes up to k world steps with the same actions, and is held after the step
  where its last robot ended (goal, collision, timeout), so its final observation stays the
  one of that step.

What a robot gets for the decision (eq. 13–14 with Δt = k·0.1 s): its rewards summed over the
world steps it ran, in an env built by `decision_env`, whose time penalty per world step is
r_time / k, so a whole decision costs r_time once and Δd is the progress over the decision; a
goal or collision ends the decision with its reward. `terminated` / `truncated` / `events` are
those of the world step where it ended. The cost of eq. 12 is scaled by Δt = k·0.1 s by the
caller (`CostConfig.dt`). With k = 1 a decision is exactly one `VectorEnv.step`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from coopuq import checks
from coopuq.rl.step_batch import NO_EVENT, StepBatch
from coopuq.sim.scenarios import EnvConfig

__all__ = ["DecisionStepper", "decision_env"]

MAX_INTERVAL = 10  # world steps (1 s): beyond that the predictor's 0.5 s horizon is outrun


def check_interval(name: str, k) -> int:
    checks.integer(name, k, minimum=1)
    if k > MAX_INTERVAL:
        raise ValueError(
            f"{name} must be at most {MAX_INTERVAL} world steps, got {checks.describe(k)}"
        )
    return int(k)


def decision_env(env: EnvConfig, k: int) -> EnvConfig:
    """The env of a policy deciding every k world steps: eq. 14's time penalty spread over the
    k world steps of a decision (r_time / k each), so that one decision pays r_time once, as a
    step of the paper's does. k = 1 returns `env` itself."""
    k = check_interval("rl.decision_interval", k)
    if k == 1:
        return env
    return replace(env, reward=replace(env.reward, time_penalty=env.reward.time_penalty / k))


class DecisionStepper:
    """k world steps of a VectorEnv per decision (module docstring).

    push: called with every world step's batch and the bool (E,) mask of the envs that moved
    in it (the observation's window buffer takes those envs only), e.g.
    `PolicyObservations.push`. on_world_step(batch, stepped (E,), running (E, R)): an optional
    observer of every world step (evaluation records trajectories at 10 Hz); `running` are the
    robots that acted in that world step.
    """

    def __init__(
        self,
        venv,
        k: int,
        push: Callable[[StepBatch, np.ndarray], None],
        on_world_step: Callable[[StepBatch, np.ndarray, np.ndarray], None] | None = None,
    ):
        self.venv, self.k = venv, check_interval("rl.decision_interval", k)
        self.push, self.on_world_step = push, on_world_step
        self.world_steps = 0  # world steps taken by the env that moved most, over all calls

    def step(self, actions: np.ndarray, last: StepBatch) -> StepBatch:
        """One decision from `last` (the batch the actions were chosen on) → the batch the
        next decision is made on, with the decision's summed rewards and how it ended."""
        e_n, r_n = last.observed.shape
        running = last.active.copy()  # robots that act in this decision
        resetting = last.env_done.copy()
        held = np.zeros(e_n, bool)
        reward = np.zeros((e_n, r_n))
        terminated, truncated = np.zeros((e_n, r_n), bool), np.zeros((e_n, r_n), bool)
        events = np.full((e_n, r_n), NO_EVENT, np.int8)
        batch = last
        for _ in range(self.k):
            stepped = ~held
            batch = self.venv.step(actions, hold=held if held.any() else None)
            self.world_steps += 1
            self.push(batch, stepped)
            moving = running & stepped[:, None]
            if self.on_world_step is not None:
                self.on_world_step(batch, stepped, moving)
            reward += np.where(moving, batch.rewards, 0.0)
            ended = moving & (batch.terminated | batch.truncated)
            terminated |= moving & batch.terminated
            truncated |= moving & batch.truncated
            events = np.where(ended, batch.events, events)
            running &= ~ended
            held |= resetting | batch.env_done
            if held.all():
                break
        return replace(
            batch, rewards=reward, terminated=terminated, truncated=truncated, events=events
        )
