"""Holonomic robots: action → desired velocity → acceleration-limited tracking → heading.

An action is the desired 2-D velocity in the robot frame (x forward, y left), in m/s.
Each step the simulator:

1. clips the desired speed to `max_speed` (the direction is kept; documented clipping);
2. rotates it into the world frame with the current heading;
3. moves the actual velocity towards it by at most `max_accel · dt` (the low-level controller);
4. turns the heading towards the direction of travel by at most `max_yaw_rate · dt`, and only
   while the robot moves faster than `turn_min_speed` (a robot standing still keeps its heading).

So a robot that keeps commanding "forward" drives straight; commanding a lateral velocity makes
it strafe first and then turn to face where it goes, as a holonomic base with a forward-facing
LiDAR mount would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopuq.geometry import rotate_vectors, wrap_angle


@dataclass(frozen=True)
class RobotConfig:
    """Robot body and controller limits (DESIGN.md: radius 0.2 m, max speed 1.0 m/s)."""

    radius: float = 0.2
    max_speed: float = 1.0
    max_accel: float = 2.0  # m/s², acceleration limit of the velocity tracker
    max_yaw_rate: float = 2.0  # rad/s
    turn_min_speed: float = 0.05  # m/s; below this the heading is kept


def clip_speed(velocity: np.ndarray, max_speed: float) -> np.ndarray:
    """Scale velocities (..., 2) whose norm exceeds `max_speed` back onto the limit."""
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    scale = np.minimum(1.0, max_speed / np.maximum(speed, 1e-12))
    return velocity * scale[..., None]


def track_velocity(
    current: np.ndarray, desired: np.ndarray, max_accel: float, dt: float
) -> np.ndarray:
    """Move world velocities (N, 2) towards `desired` (N, 2) by at most max_accel·dt each."""
    delta = desired - current
    return current + clip_speed(delta, max_accel * dt)


def turn_heading(
    heading: np.ndarray, velocity: np.ndarray, cfg: RobotConfig, dt: float
) -> np.ndarray:
    """Turn headings (N,) towards the direction of the world velocities (N, 2), rate-limited."""
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    target = np.arctan2(velocity[:, 1], velocity[:, 0])
    error = wrap_angle(target - heading)
    step = np.clip(error, -cfg.max_yaw_rate * dt, cfg.max_yaw_rate * dt)
    return wrap_angle(np.where(speed > cfg.turn_min_speed, heading + step, heading))


def command_to_world(action: np.ndarray, heading: np.ndarray, max_speed: float) -> np.ndarray:
    """Robot-frame actions (N, 2) → speed-clipped world-frame desired velocities (N, 2)."""
    return rotate_vectors(clip_speed(action, max_speed), heading)


def validate_actions(actions: dict, agents: list[str]) -> np.ndarray:
    """Stack a {agent: (2,)} action dict in `agents` order, rejecting bad actions.

    Raises ValueError naming the agent for a missing action, a wrong shape or a NaN/inf.
    """
    out = np.zeros((len(agents), 2), dtype=np.float64)
    for i, agent in enumerate(agents):
        if agent not in actions:
            raise ValueError(f"missing action for agent {agent!r}")
        a = np.asarray(actions[agent], dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(
                f"action for agent {agent!r} must have shape (2,) (vx, vy in the robot frame), "
                f"got shape {a.shape}"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action for agent {agent!r} contains NaN or inf: {a.tolist()}")
        out[i] = a
    return out
