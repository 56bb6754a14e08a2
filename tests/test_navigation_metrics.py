"""Navigation metrics on hand-made episode records: rates, NT, PL, AA (m/s²) and the authors'
per-episode sum of speed changes."""

from __future__ import annotations

import numpy as np
import pytest

from coopuq.metrics import robot_outcomes, summarize
from coopuq.metrics.navigation import average_acceleration, speed_change_sum_authors
from coopuq.sim.episode import EpisodeRecord
from coopuq.sim.events import COLLISION_OBSTACLE, GOAL, TIMEOUT

DT = 0.2


def _record(agents: dict[str, tuple[str, list, list]]) -> EpisodeRecord:
    """agents: name -> (event, xy per step, velocity per step); the event is at the last row."""
    steps = max(len(xy) for _, xy, _ in agents.values())
    n = len(agents)
    poses, vels = np.zeros((steps, n, 3)), np.zeros((steps, n, 2))
    active = np.zeros((steps, n), dtype=bool)
    for i, (_, xy, v) in enumerate(agents.values()):
        poses[: len(xy), i, :2], vels[: len(v), i] = xy, v
        active[: len(xy) - 1, i] = True
    return EpisodeRecord(
        agents=list(agents),
        dt=DT,
        poses=poses,
        velocities=vels,
        active=active,
        events={a: e for a, (e, _, _) in agents.items()},
        end_step={a: len(xy) - 1 for a, (_, xy, _) in agents.items()},
        returns=dict.fromkeys(agents, 0.0),
    )


# Robot a reaches its goal at step 5, one metre per step along x. Its velocities from rest:
# changes (0.2, 0), (0.2, 0), (0, 0.3), (0.4, 0.3) -> |Δv| 0.2, 0.2, 0.3, 0.5, mean 0.3 m/s a
# step = 1.5 m/s²; speeds 0, 0.2, 0.4, 0.5, 1.0 -> the authors skip the start from rest:
# 0.2 + 0.1 + 0.5 = 0.8 m/s. Row 5 is the world's removal (velocity 0), not a motion.
GOAL_ROBOT = (
    GOAL,
    [(x, 0.0) for x in range(6)],
    [(0, 0), (0.2, 0), (0.4, 0), (0.4, 0.3), (0.8, 0.6), (0, 0)],
)
# Robot b stops once and hits an obstacle at step 4: |Δv| 0.5, 0.5, 0.5 -> 2.5 m/s²; speeds
# 0, 0.5, 0, 0.5 -> only the drop after a moving step counts: 0.5 m/s.
CRASH_ROBOT = (
    COLLISION_OBSTACLE,
    [(0, 1), (0.1, 1), (0.1, 1), (0.1, 1.1), (0.1, 1.1)],
    [(0, 0), (0.5, 0), (0, 0), (0, 0.5), (0, 0)],
)
# Robot c times out after one step: nothing before its last step changes, AA 0.
TIMEOUT_ROBOT = (TIMEOUT, [(5, 5), (5.06, 5)], [(0, 0), (0.3, 0)])


def test_acceleration_definitions_by_hand():
    v = np.array([(0, 0), (0.2, 0), (0.4, 0), (0.4, 0.3), (0.8, 0.6)])
    assert average_acceleration(v, DT) == pytest.approx(1.5)
    assert average_acceleration(v, 0.1) == pytest.approx(3.0)  # per second, not per step
    assert speed_change_sum_authors(v) == pytest.approx(0.8)
    assert average_acceleration(v[:1], DT) == 0.0 and speed_change_sum_authors(v[:1]) == 0.0


def test_robot_outcomes_leave_the_removal_step_out():
    ep = _record({"a": GOAL_ROBOT, "b": CRASH_ROBOT})
    a, b = robot_outcomes(ep)
    assert a["agent"] == "a" and a["event"] == GOAL
    assert a["time"] == pytest.approx(5 * DT) and a["path_length"] == pytest.approx(5.0)
    # With the removal's drop from 1 m/s to 0 these would be 2.2 m/s² and 1.8 m/s.
    assert a["avg_accel"] == pytest.approx(1.5)
    assert a["accel_sum_authors"] == pytest.approx(0.8)
    assert b["event"] == COLLISION_OBSTACLE and b["path_length"] == pytest.approx(0.2)
    assert b["avg_accel"] == pytest.approx(2.5)
    assert b["accel_sum_authors"] == pytest.approx(0.5)


def test_summarize_by_hand():
    episodes = [_record({"a": GOAL_ROBOT, "b": CRASH_ROBOT}), _record({"c": TIMEOUT_ROBOT})]
    s = summarize(episodes)
    assert s["episodes"] == 2 and s["robots"] == 3
    assert s["SR"] == pytest.approx(1 / 3) and s["CR_obs"] == pytest.approx(1 / 3)
    assert s["TR"] == pytest.approx(1 / 3) and s["CR_npc"] == 0.0 and s["CR_robot"] == 0.0
    # NT and PL over the one successful robot; AA over all three.
    assert s["NT"] == pytest.approx(1.0) and s["PL"] == pytest.approx(5.0)
    assert s["AA"] == pytest.approx((1.5 + 2.5 + 0.0) / 3)
    assert s["AA_authors"] == pytest.approx((0.8 + 0.5 + 0.0) / 3)
    none_reached = summarize(episodes[1:])
    assert np.isnan(none_reached["NT"]) and np.isnan(none_reached["PL"])
    with pytest.raises(ValueError, match="no episodes"):
        summarize([])
