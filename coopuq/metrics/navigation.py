"""Navigation metrics (§V-B, Table II): SR, CR (obstacle, NPC, robot), TR, NT, PL, AA.

Navigation metrics are per robot and episode; `summarize` averages over robots and episodes.
Navigation time and path length are averaged over successful robots only, as is usual for these
metrics (CrowdNav).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopuq.rl.reward import (
    COLLISION_HUMAN,
    COLLISION_OBSTACLE,
    COLLISION_ROBOT,
    GOAL,
    TIMEOUT,
)
from coopuq.sim.episode import EpisodeRecord


def robot_outcomes(ep: EpisodeRecord) -> list[dict]:
    """One dict per robot: event, navigation time (s), path length (m), mean |Δv| per step (m/s)."""
    out = []
    for i, agent in enumerate(ep.agents):
        end = ep.end_step[agent]
        xy = ep.poses[: end + 1, i, :2]
        v = ep.velocities[: end + 1, i]
        out.append(
            {
                "agent": agent,
                "event": ep.events[agent],
                "time": end * ep.dt,
                "path_length": float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=-1))),
                "avg_accel": float(np.mean(np.linalg.norm(np.diff(v, axis=0), axis=-1)))
                if end > 0
                else 0.0,
            }
        )
    return out


def summarize(episodes: Sequence[EpisodeRecord]) -> dict[str, float]:
    """SR, CR_obs, CR_npc (humans), CR_robot, TR, NT, PL, AA over all robots of all episodes."""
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
    }
