"""The MAPPO loop end to end at smoke size: it runs, logs, checkpoints, resumes exactly."""

import dataclasses

import pytest
import torch

from coopuq.models.policy import PolicyNetConfig
from coopuq.perception.config import WindowConfig
from coopuq.rl import train as train_module
from coopuq.rl.config import AlgoConfig, RLConfig
from coopuq.rl.cost import CostConfig
from coopuq.rl.lagrange import LagrangeConfig
from coopuq.rl.observations import ObservationConfig
from coopuq.rl.progress import TIMING
from coopuq.rl.train import PolicySetup, TrainingDiverged, train_policy
from coopuq.sim.scenarios import load_scenario

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def smoke_setup(iterations=2, checkpoint_every=1, algo="mappo", seed=0, plot=False) -> PolicySetup:
    env = load_scenario("train", max_steps=15, num_pedestrians=[2, 3])
    window = WindowConfig(fusion="none")
    observation = ObservationConfig(obs="perception")
    net = PolicyNetConfig.smoke(map_frames=window.past, map_channels=1)
    rl = RLConfig(
        num_envs=2,
        rollout=10,
        total_env_steps=2 * 10 * iterations,
        checkpoint_every=checkpoint_every,
        seed=seed,
        progress=False,
        plot=plot,
    )
    lag = LagrangeConfig(cost_limit=0.01)
    algo_cfg = AlgoConfig(name=algo, epochs=2, minibatches=2, chunk=5, lagrange=lag)
    return PolicySetup(env, window, observation, net, algo_cfg, CostConfig(), rl, "none", "none")


def weights(out):
    return torch.load(out / "policy.pt", weights_only=True)


def deterministic_rows(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.mark.slow
def test_training_logs_every_iteration_and_leaves_a_policy_and_curves(tmp_path):
    summary = train_policy(smoke_setup(plot=True), tmp_path, trained_as={"obs": "perception"})
    rows = summary["rows"]
    assert [r["iteration"] for r in rows] == ["1", "2"]
    assert int(rows[-1]["env_steps"]) == 2 * 2 * 10
    assert float(rows[0]["agent_steps"]) > 0 and float(rows[0]["entropy"]) > 0
    assert (tmp_path / "learning_curves.png").stat().st_size > 1000
    assert weights(tmp_path)  # a weights-only state dict


def test_a_resumed_run_ends_where_the_uninterrupted_one_does(tmp_path):
    setup = smoke_setup(iterations=2, checkpoint_every=1)
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train_policy(setup, whole)
    train_policy(setup, cut)
    # as if killed during iteration 2: its checkpoint was never pointed at
    (cut / "checkpoints" / "latest.json").write_text('{"checkpoint": "iter-000001.pt"}')
    resumed = train_policy(setup, cut)
    a, b = weights(whole), weights(cut)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    whole_rows = deterministic_rows(train_module.ProgressLog(whole, resume_after=2).rows())
    assert deterministic_rows(resumed["rows"]) == whole_rows


@pytest.mark.slow
def test_another_seed_gives_another_policy_and_the_same_seed_the_same(tmp_path):
    train_policy(smoke_setup(iterations=1, seed=0), tmp_path / "a")
    train_policy(smoke_setup(iterations=1, seed=0), tmp_path / "b")
    train_policy(smoke_setup(iterations=1, seed=1), tmp_path / "c")
    a, b, c = (weights(tmp_path / n) for n in "abc")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not all(torch.equal(a[k], c[k]) for k in a)


def test_a_nan_loss_stops_training_naming_the_iteration_and_the_loss(tmp_path, monkeypatch):
    monkeypatch.setattr(train_module, "value_loss", lambda *a, **k: torch.tensor(float("nan")))
    with pytest.raises(TrainingDiverged, match=r"iteration 1: the value loss is nan"):
        train_policy(smoke_setup(iterations=1), tmp_path)


def test_mappo_lagrangian_moves_lambda_from_the_measured_cost(tmp_path, monkeypatch):
    # a perception observation has no forecast: give every robot a fixed cost per step
    monkeypatch.setattr(
        train_module, "step_costs", lambda obs, observed, *a: observed.reshape(-1) * 0.5
    )
    summary = train_policy(smoke_setup(iterations=1, algo="mappo_lag"), tmp_path)
    (row,) = summary["rows"]
    assert float(row["cost"]) == pytest.approx(0.5)
    assert float(row["lambda"]) > 0.001  # cost 0.5 > ε = 0.01: λ rises from its 0.001


def test_a_checkpoint_of_another_run_config_is_refused(tmp_path):
    setup = smoke_setup(iterations=1)
    train_policy(setup, tmp_path, config_key={"rl": {"rollout": 10}})
    from coopuq.models.checkpoint import CheckpointMismatchError

    other = dataclasses.replace(setup, rl=dataclasses.replace(setup.rl, total_env_steps=40))
    with pytest.raises(CheckpointMismatchError, match=r"rl.rollout: checkpoint 10, config 20"):
        train_policy(other, tmp_path, config_key={"rl": {"rollout": 20}})
