"""Navigation metrics (§V-B, Table II): SR, CR (obstacle, NPC, robot), TR, NT, PL, AA.

Navigation metrics are per robot and episode; `summarize` averages over robots and episodes.
Navigation time and path length are averaged over successful robots only, as is usual for these
metrics (CrowdNav) and as the authors do; AA over all robots (the authors: over all episodes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopuq.sim.episode import EpisodeRecord
from coopuq.sim.events import (
    COLLISION_HUMAN,
    COLLISION_OBSTACLE,
    COLLISION_ROBOT,
    GOAL,
    TIMEOUT,
)


def moving_velocities(ep: EpisodeRecord, i: int) -> np.ndarray:
    """(end, 2) world-frame velocities of robot i from the reset to the step before its event.

    The terminal step is left out: the world takes a robot that reached its goal or collided
    out with its velocity set to 0, so the last recorded value is a removal, not a motion (the
    authors skip the step of a done robot too). Row 0 is the velocity at reset (at rest).
    """
    return ep.velocities[: ep.end_step[ep.agents[i]], i]


def average_acceleration(velocities: np.ndarray, dt: float) -> float:
    """AA (§V-B, "the mean step-to-step change in velocity"), in m/s²:
    mean over steps k of |v_k − v_{k−1}| / Δt, with v the (T, 2) velocities Δt apart.

    0.0 when there is no step-to-step change to measure (T < 2).
    """
    if len(velocities) < 2:
        return 0.0
    return float(np.mean(np.linalg.norm(np.diff(velocities, axis=0), axis=-1)) / dt)


def speed_change_sum_authors(velocities: np.ndarray) -> float:
    """The authors' AA of one episode, in m/s (a sum, not an acceleration): Σ_k |s_k − s_{k−1}|
    over steps whose previous speed s_{k−1} > 0, with s = |v| the speed (onpolicy/runner/shared/
    mpe_runner.py, `velocity_changes_single`; they take s = |Δposition| / 0.2 s and skip the
    first step after a reset and the step of a done robot). So a start from rest, or from any
    stop, is not counted. velocities: (T, 2).
    """
    s = np.linalg.norm(velocities, axis=-1)
    return float(np.sum(np.abs(np.diff(s))[s[:-1] > 0]))


def robot_outcomes(ep: EpisodeRecord) -> list[dict]:
    """One dict per robot: event, navigation time `time` (s), `path_length` (m), `avg_accel`
    (AA, m/s²) and `accel_sum_authors` (the authors' per-episode Σ|Δspeed|, m/s); the two
    acceleration fields over `moving_velocities`."""
    out = []
    for i, agent in enumerate(ep.agents):
        end = ep.end_step[agent]
        xy = ep.poses[: end + 1, i, :2]
        v = moving_velocities(ep, i)
        out.append(
            {
                "agent": agent,
                "event": ep.events[agent],
                "time": end * ep.dt,
                "path_length": float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=-1))),
                "avg_accel": average_acceleration(v, ep.dt),
                "accel_sum_authors": speed_change_sum_authors(v),
            }
        )
    return out


def summarize(episodes: Sequence[EpisodeRecord]) -> dict[str, float]:
    """SR, CR_obs, CR_npc (humans), CR_robot, TR (rates over robots), NT (s) and PL (m) over the
    robots that reached their goal, AA (m/s²) and AA_authors (m/s, the authors' Σ|Δspeed| per
    episode) over all robots, for all robots of all episodes."""
    rows = [r for ep in episodes for r in robot_outcomes(ep)]
    if not rows:
        raise ValueError("no episodes to summarize")

    def rate(event: str) -> float:
        return float(np.mean([r["event"] == event for r in rows]))

    ok = [r for r in rows if r["event"] == GOAL]
    return {
        "episodes": len(episodes),
        "robots": len(rows),
        "SR": rate(GOAL),
        "CR_obs": rate(COLLISION_OBSTACLE),
        "CR_npc": rate(COLLISION_HUMAN),
        "CR_robot": rate(COLLISION_ROBOT),
        "TR": rate(TIMEOUT),
        "NT": float(np.mean([r["time"] for r in ok])) if ok else float("nan"),
        "PL": float(np.mean([r["path_length"] for r in ok])) if ok else float("nan"),
        "AA": float(np.mean([r["avg_accel"] for r in rows])),
        "AA_authors": float(np.mean([r["accel_sum_authors"] for r in rows])),
    }
