"""Holonomic robots: action → desired velocity → acceleration-limited tracking → heading.

An action is the desired 2-D velocity in the robot frame (x forward, y left), in m/s.
Each step the simulator:

1. clips the desired speed to `max_speed` (the direction is kept, however large the action);
2. rotates it into the world frame with the current heading;
3. moves the actual velocity towards it by at most `max_accel · dt` (the low-level controller);
4. turns the heading towards the direction of travel by at most `max_yaw_rate · dt`, and only
   while the robot moves faster than `turn_min_speed` (a robot standing still keeps its heading).

So a robot that keeps commanding "forward" drives straight; commanding a lateral velocity makes
it strafe first and then turn to face where it goes, as a holonomic base with a forward-facing
LiDAR mount would.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numba
import numpy as np

from coopuq import limits
from coopuq.checks import describe, real_number
from coopuq.geometry import rotate_vectors, wrap_angle


@dataclass(frozen=True)
class RobotConfig:
    """Robot body and controller limits (docs/conventions.md: radius 0.2 m, max speed 1.0 m/s)."""

    radius: float = 0.2
    max_speed: float = 1.0
    max_accel: float = 2.0  # m/s², acceleration limit of the velocity tracker
    max_yaw_rate: float = 2.0  # rad/s
    turn_min_speed: float = 0.05  # m/s; below this the heading is kept

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            zero_ok = f.name == "turn_min_speed"
            number = real_number(value)
            if (
                number is None
                or not np.isfinite(number)
                or number < 0
                or (number == 0 and not zero_ok)
            ):
                least = ">= 0" if zero_ok else "> 0"
                raise ValueError(f"robot.{f.name} must be a finite number {least}, got {value!r}")
            if number > limits.SPEED:
                raise ValueError(
                    f"robot.{f.name} must be at most {limits.SPEED:g} (coopuq.limits), "
                    f"got {value!r}"
                )


def clip_speed(velocity: np.ndarray, max_speed: float) -> np.ndarray:
    """Scale velocities (..., 2) whose norm exceeds `max_speed` back onto the limit.

    The norm must be finite: `action_velocity` brings huge actions into range first.
    """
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


# The simulator's per-step path: the functions above, fused into loops over the few robots
# (numpy's per-call overhead on arrays of three rows was most of their cost). They perform the
# same floating-point operations in the same order, so they return the same bits
# (tests/test_sim_kernels.py checks them against the functions above).


@numba.njit(cache=True)
def _clip_scale(x: float, y: float, limit: float) -> float:
    return min(1.0, limit / max(math.hypot(x, y), 1e-12))


@numba.njit(cache=True)
def track_commands(
    action: np.ndarray,
    heading: np.ndarray,
    velocity: np.ndarray,
    active: np.ndarray,
    max_speed: float,
    max_delta: float,
) -> np.ndarray:
    """New world velocities (N, 2): `track_velocity(velocity, command_to_world(action, heading,
    max_speed), max_accel, dt)` with max_delta = max_accel·dt, and 0 for inactive robots."""
    out = np.zeros((action.shape[0], 2))
    for i in range(action.shape[0]):
        if not active[i]:
            continue
        scale = _clip_scale(action[i, 0], action[i, 1], max_speed)
        ax, ay = action[i, 0] * scale, action[i, 1] * scale
        c, s = math.cos(heading[i]), math.sin(heading[i])
        dx = (c * ax - s * ay) - velocity[i, 0]
        dy = (s * ax + c * ay) - velocity[i, 1]
        scale = _clip_scale(dx, dy, max_delta)
        out[i, 0] = velocity[i, 0] + dx * scale
        out[i, 1] = velocity[i, 1] + dy * scale
    return out


@numba.njit(cache=True)
def _wrap(theta: float) -> float:
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


@numba.njit(cache=True)
def turn_active(
    heading: np.ndarray,
    velocity: np.ndarray,
    active: np.ndarray,
    max_turn: float,
    min_speed: float,
) -> None:
    """`turn_heading` in place for the active robots, max_turn = max_yaw_rate·dt; the headings
    of inactive robots stay as they are (not even wrapped)."""
    for i in range(heading.shape[0]):
        if not active[i]:
            continue
        vx, vy = velocity[i, 0], velocity[i, 1]
        h = heading[i]
        if math.hypot(vx, vy) > min_speed:
            error = _wrap(math.atan2(vy, vx) - h)
            h = h + min(max(error, -max_turn), max_turn)
        heading[i] = _wrap(h)


# Beyond this a component could overflow the speed norm (float64 ends at 1.8e308). An action so
# large is clipped to max_speed anyway, so it is scaled down to this size, its direction kept.
LARGEST_ACTION = 1e150


def action_velocity(value, agent: str) -> tuple[float, float]:
    """One agent's action as finite floats (vx, vy); anything else is a ValueError.

    Only real numbers are actions: complex values would lose their imaginary part, and bools,
    text and objects are mistakes. NaN and inf are refused rather than read as "stop", so a
    policy that diverges is noticed at once.
    """
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError):  # ragged sequences, objects numpy rejects
        raw = None
    if raw is None or raw.dtype.kind not in "iuf":
        kind = "unreadable" if raw is None else f"dtype {raw.dtype}"
        raise ValueError(
            f"action for agent {agent!r} must be real numbers (vx, vy), got {kind}: "
            f"{describe(value)}"
        )
    if raw.shape != (2,):
        raise ValueError(
            f"action for agent {agent!r} must have shape (2,) (vx, vy in the robot frame), "
            f"got shape {raw.shape}"
        )
    if raw.dtype.itemsize > 8:  # long double: beyond float64's range it becomes inf, refused
        with np.errstate(over="ignore"):
            raw = raw.astype(np.float64)
    vx, vy = (float(v) for v in raw.tolist())
    if not (math.isfinite(vx) and math.isfinite(vy)):
        raise ValueError(f"action for agent {agent!r} contains NaN or inf: {[vx, vy]}")
    largest = max(abs(vx), abs(vy))
    if largest > LARGEST_ACTION:
        vx, vy = vx / largest * LARGEST_ACTION, vy / largest * LARGEST_ACTION
    return vx, vy


def validate_actions(actions, agents: list[str], known=None) -> np.ndarray:
    """Stack a {agent: (2,)} action dict in `agents` order, rejecting bad actions.

    Raises ValueError naming the agent for a missing action, a wrong shape or dtype, a NaN/inf,
    or an agent outside `known` (names, as a list or dict; default `agents`). Actions of known
    agents that are not in `agents` (done ones) are ignored.
    """
    if not isinstance(actions, Mapping):
        raise ValueError(
            f"actions must be a dict {{agent: (vx, vy)}}, got {type(actions).__name__}"
        )
    known = agents if known is None else known
    unknown = [a for a in actions if a not in known]
    if unknown:
        raise ValueError(f"actions for unknown agent(s) {describe(unknown)}; agents: {list(known)}")
    out = np.zeros((len(agents), 2), dtype=np.float64)
    for i, agent in enumerate(agents):
        if agent not in actions:
            raise ValueError(f"missing action for agent {agent!r}")
        out[i] = action_velocity(actions[agent], agent)
    return out
