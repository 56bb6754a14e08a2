"""Navigation metrics (§V-B, Table II): SR, CR (obstacle, NPC, robot), TR, NT, PL, AA, and the
social ITR and SD (coopuq.metrics.social).

Navigation metrics are per robot and episode; `summarize` averages over robots and episodes.
Navigation time and path length are averaged over successful robots only, as is usual for these
metrics (CrowdNav) and as the authors do; AA over all robots (the authors: over all episodes).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopuq.metrics.intervals import spread, wilson_interval
from coopuq.metrics.social import PERSONAL_SPACE, intrusion_time_ratio, social_distance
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


def robot_outcomes(ep: EpisodeRecord, personal_space: float = PERSONAL_SPACE) -> list[dict]:
    """One dict per robot: event, navigation time `time` (s), `path_length` (m), `avg_accel`
    (AA, m/s²) and `accel_sum_authors` (the authors' per-episode Σ|Δspeed|, m/s); the two
    acceleration fields over `moving_velocities`. With the clearance recorded, `itr` and `sd`
    (m) over the positions after each of the robot's steps (rows 1 … end)."""
    out = []
    for i, agent in enumerate(ep.agents):
        end = ep.end_step[agent]
        xy = ep.poses[: end + 1, i, :2]
        v = moving_velocities(ep, i)
        row = {
            "agent": agent,
            "event": ep.events[agent],
            "time": end * ep.dt,
            "path_length": float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=-1))),
            "avg_accel": average_acceleration(v, ep.dt),
            "accel_sum_authors": speed_change_sum_authors(v),
        }
        if ep.clearance is not None:
            c = ep.clearance[1 : end + 1, i]
            row["itr"] = intrusion_time_ratio(c, personal_space)
            row["sd"] = social_distance(c, personal_space)
        out.append(row)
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


RATE_EVENTS = {
    "SR": (GOAL,),
    "CR": (COLLISION_OBSTACLE, COLLISION_HUMAN, COLLISION_ROBOT),
    "CR_obs": (COLLISION_OBSTACLE,),
    "CR_npc": (COLLISION_HUMAN,),
    "CR_robot": (COLLISION_ROBOT,),
    "TR": (TIMEOUT,),
}
# metric -> (robot_outcomes field, over successful robots only)
MEAN_FIELDS = {
    "NT": ("time", True),
    "PL": ("path_length", True),
    "AA": ("avg_accel", False),
    "AA_authors": ("accel_sum_authors", False),
    "ITR": ("itr", False),
    "SD": ("sd", False),
}


def table2_metrics(per_robot: Sequence[Sequence[dict]]) -> dict[str, dict]:
    """Table II's metrics of one scenario with their spread, from `robot_outcomes` of every
    episode (episodes × robots, robot slots in the same order in every episode).

    Rates: mean over robot-episodes, `per_robot` (the rate of each robot slot), `robot_std`
    (their population std: the paper's ±), `count`, `n` and the Wilson 95 % `ci95`. Means: the
    mean over robot-episodes that have a value (NT and PL: successes; SD: robots with an
    intrusion), `per_robot`, `robot_std` and `n`.
    """
    slots = max(len(ep) for ep in per_robot)
    out: dict[str, dict] = {}
    for name, events in RATE_EVENTS.items():
        hits = [[r["event"] in events for r in ep] for ep in per_robot]
        flat = [h for ep in hits for h in ep]
        count, n = int(sum(flat)), len(flat)
        by_slot = [np.mean([ep[k] for ep in hits if k < len(ep)]) for k in range(slots)]
        lo, hi = wilson_interval(count, n)
        out[name] = {
            **spread(by_slot),
            "mean": count / n,
            "count": count,
            "n": n,
            "ci95": [lo, hi],
        }
    for name, (key, successes_only) in MEAN_FIELDS.items():
        slot_values: list[list[float]] = [[] for _ in range(slots)]
        for ep in per_robot:
            for k, r in enumerate(ep):
                if successes_only and r["event"] != GOAL:
                    continue
                value = r.get(key, float("nan"))
                if np.isfinite(value):
                    slot_values[k].append(value)
        values = [v for vs in slot_values for v in vs]
        out[name] = {
            **spread([np.mean(vs) if vs else np.nan for vs in slot_values]),
            "mean": float(np.mean(values)) if values else None,
            "n": len(values),
        }
    return out
