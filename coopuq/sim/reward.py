"""Per-robot reward, eq. 13–14.

Sign convention: the paper prints Δd = d_target^{t+1} − d_target^t, which would reward moving
away from the goal. We use the intended progress term Δd = d^t − d^{t+1}, the *decrease* in
distance to the goal, so approaching the goal earns 5·Δd > 0.

The goal term is paid on the `goal` event, which the world raises within
`EnvConfig.goal_radius` (D_goal) of the goal: the radius is the scenario's, defined once there.
Which event wins when several coincide is fixed in `coopuq.sim.events`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from coopuq import limits
from coopuq.checks import real_number
from coopuq.sim.events import COLLISION_HUMAN, COLLISION_OBSTACLE, COLLISION_ROBOT, GOAL


@dataclass(frozen=True)
class RewardConfig:
    """Constants of eq. 13–14 (paper values); D_goal is `EnvConfig.goal_radius`."""

    goal: float = 10.0
    collision_obstacle: float = -10.0
    collision_robot: float = -15.0
    collision_human: float = -20.0
    progress_scale: float = 5.0  # f
    time_penalty: float = -0.1  # r_time

    def __post_init__(self) -> None:
        for f in fields(self):
            value = real_number(getattr(self, f.name))
            if value is None or not math.isfinite(value) or abs(value) > limits.REWARD:
                raise ValueError(
                    f"reward.{f.name} must be a finite number of magnitude at most "
                    f"{limits.REWARD:g} (coopuq.limits), got {getattr(self, f.name)!r}"
                )


def progress_reward(dist_before: float, dist_after: float, cfg: RewardConfig) -> float:
    """Eq. 14: r_dis = f·Δd + r_time with Δd = d^t − d^{t+1} (positive when approaching)."""
    return cfg.progress_scale * (dist_before - dist_after) + cfg.time_penalty


def step_reward(
    event: str | None, dist_before: float, dist_after: float, cfg: RewardConfig
) -> float:
    """Eq. 13 for one robot and one step.

    `event` is the robot's terminal event of this step (None while running, `timeout` counts as
    running: truncation is not a penalty in eq. 13).
    """
    if event == GOAL:
        return cfg.goal
    if event == COLLISION_OBSTACLE:
        return cfg.collision_obstacle
    if event == COLLISION_ROBOT:
        return cfg.collision_robot
    if event == COLLISION_HUMAN:
        return cfg.collision_human
    return progress_reward(dist_before, dist_after, cfg)
