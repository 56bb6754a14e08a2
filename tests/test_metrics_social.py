"""ITR, SD, the clearance they read, Wilson intervals and Table II's per-scenario summary,
against hand-worked cases and scipy's Wilson interval."""

import math

import numpy as np
import pytest

from coopuq.geometry import nearest_disk_clearance
from coopuq.metrics.intervals import spread, wilson_interval
from coopuq.metrics.navigation import table2_metrics
from coopuq.metrics.social import intrusion_time_ratio, social_distance
from coopuq.sim.events import COLLISION_HUMAN, GOAL, TIMEOUT


def test_clearance_is_the_gap_between_bodies_to_the_nearest_pedestrian():
    robots = np.array([[0.0, 0.0], [10.0, 0.0]])
    peds = np.array([[3.0, 4.0], [10.0, 1.0]])  # 5 m and 1 m from the first, 11.4 and 1 m away
    got = nearest_disk_clearance(robots, 0.2, peds, np.array([0.3, 0.5]))
    np.testing.assert_allclose(got, [5.0 - 0.3 - 0.2, 1.0 - 0.5 - 0.2])
    assert np.isinf(nearest_disk_clearance(robots, 0.2, np.zeros((0, 2)), np.zeros(0))).all()


def test_a_scripted_pass_by_gives_the_hand_worked_itr_and_sd():
    # a pedestrian passes: clearance per step 2.0, 1.0, 0.4, 0.1, 0.3, 0.9, 2.0 (m)
    clearance = np.array([2.0, 1.0, 0.4, 0.1, 0.3, 0.9, 2.0])
    assert intrusion_time_ratio(clearance, 0.5) == pytest.approx(3 / 7)
    assert social_distance(clearance, 0.5) == pytest.approx((0.4 + 0.1 + 0.3) / 3)
    assert intrusion_time_ratio(clearance, 0.05) == 0.0
    assert math.isnan(social_distance(clearance, 0.05))
    assert intrusion_time_ratio(np.array([]), 0.5) == 0.0


@pytest.mark.parametrize("count, n", [(0, 10), (3, 10), (10, 10), (37, 300), (1, 1)])
def test_wilson_interval_matches_scipy_and_stays_on_its_side_of_the_rate(count, n):
    stats = pytest.importorskip("scipy.stats")
    ref = stats.binomtest(count, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(count, n)
    assert (lo, hi) == pytest.approx((ref.low, ref.high), abs=1e-12)
    assert lo <= count / n <= hi
    if count == 0:
        assert lo == 0.0
    if count == n:
        assert hi == 1.0


def test_wilson_interval_refuses_a_count_outside_its_total_and_has_none_for_no_trials():
    with pytest.raises(ValueError, match="count 5 is not in"):
        wilson_interval(5, 4)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_spread_leaves_out_slots_without_a_value():
    s = spread([1.0, float("nan"), 3.0])
    assert s == {"mean": 2.0, "per_robot": [1.0, None, 3.0], "robot_std": 1.0}


def _robot(event, time=10.0, path=12.0, itr=0.1, sd=0.3):
    return {"event": event, "time": time, "path_length": path, "avg_accel": 0.5,
            "accel_sum_authors": 1.0, "itr": itr, "sd": sd}  # fmt: skip


def test_table2_metrics_of_two_episodes_by_hand():
    episodes = [
        [_robot(GOAL, time=10.0), _robot(COLLISION_HUMAN), _robot(GOAL, time=14.0, sd=0.2)],
        [_robot(GOAL, time=12.0), _robot(GOAL, time=20.0), _robot(TIMEOUT, sd=float("nan"))],
    ]
    m = table2_metrics(episodes)
    assert m["SR"]["count"] == 4 and m["SR"]["n"] == 6 and m["SR"]["mean"] == pytest.approx(4 / 6)
    assert m["SR"]["per_robot"] == [1.0, 0.5, 0.5]
    assert m["SR"]["robot_std"] == pytest.approx(np.std([1.0, 0.5, 0.5]))
    assert m["CR"]["count"] == 1 and m["CR_npc"]["count"] == 1 and m["TR"]["count"] == 1
    assert m["SR"]["ci95"] == pytest.approx(list(wilson_interval(4, 6)))
    # NT over successes only: slot 0: 10, 12 -> 11; slot 1: 20; slot 2: 14
    assert m["NT"]["mean"] == pytest.approx((10 + 12 + 20 + 14) / 4) and m["NT"]["n"] == 4
    assert m["NT"]["per_robot"] == [11.0, 20.0, 14.0]
    # SD over robots with an intrusion (a NaN is a robot without one)
    assert m["SD"]["n"] == 5 and m["SD"]["mean"] == pytest.approx((0.3 * 4 + 0.2) / 5)
