"""Episode outcomes and the per-iteration log."""

import numpy as np

from coopuq.rl.progress import COLUMNS, EpisodeTracker, ProgressLog, pooled_mean
from coopuq.sim.events import EVENTS


def code(name):
    return EVENTS.index(name)


def test_sr_and_cr_count_the_robots_whose_episode_ended():
    tracker = EpisodeTracker(1, 3)
    acted = np.ones((1, 3), bool)
    none = np.zeros((1, 3), bool)
    events = np.full((1, 3), -1)
    tracker.record(np.array([[1.0, 2.0, 3.0]]), acted, none, none, events)
    terminated = np.array([[True, True, False]])
    events = np.array([[code("goal"), code("collision_human"), -1]])
    tracker.record(np.array([[10.0, -20.0, 1.0]]), acted, terminated, none, events)
    truncated = np.array([[False, False, True]])
    events = np.array([[-1, -1, code("timeout")]])
    # robots 0 and 1 left the world: they no longer act, and their rewards do not count
    tracker.record(
        np.array([[5.0, 5.0, 1.0]]), np.array([[False, False, True]]), none, truncated, events
    )
    s = tracker.summary()
    assert s["episodes"] == 3
    assert s["sr"] == 1 / 3 and s["cr"] == 1 / 3
    assert s["return"] == (11.0 + -18.0 + 5.0) / 3
    assert tracker.summary()["episodes"] == 0


def test_resume_drops_the_rows_after_the_checkpoint(tmp_path):
    log = ProgressLog(tmp_path)
    for i in range(1, 5):
        log.append({"iteration": i, "sr": 0.5})
    ProgressLog(tmp_path, resume_after=2)
    rows = ProgressLog.__new__(ProgressLog)
    rows.path = tmp_path / "progress.csv"
    assert [r["iteration"] for r in rows.rows()] == ["1", "2"]
    assert list(rows.rows()[0]) == list(COLUMNS)
    ProgressLog(tmp_path)  # a fresh run starts an empty log
    assert rows.rows() == []


def test_pooled_mean_weights_each_iteration_by_its_episodes():
    rates = np.array([1.0, 0.0, np.nan, 0.5, 0.0])
    episodes = np.array([1, 3, 0, 4, 2])
    got = pooled_mean(rates, episodes, window=2)
    # by hand: [1/1, (1+0)/(1+3), 0/3, 2/4, 2/6]
    np.testing.assert_allclose(got, [1.0, 0.25, 0.0, 0.5, 2 / 6])
    assert np.isnan(pooled_mean(np.array([np.nan, 0.2]), np.array([0, 0]), 3)).all()


def test_the_curves_title_uses_the_papers_names():
    from coopuq.jobs.config import compose
    from coopuq.jobs.policy import setup_for
    from coopuq.rl.train import _title

    setup = setup_for(compose(["job=policy", "out_dir=/tmp/x", "policy=coopuq", "fusion=early"]))
    title = _title(setup, "coopuq")
    assert title.startswith("CMARL with uncertainty fusion (CoopUQ), Early fusion")
    assert "(MAPPO-Lagrangian)" in title and "decisions every 0.2 s" in title
    perception = setup_for(compose(["job=policy", "out_dir=/tmp/x", "policy=perception",
                                    "fusion=none"]))  # fmt: skip
    assert _title(perception, "perception").startswith("Perception only, no cooperation (MAPPO)")
