"""Issue 19 §5, the checkpoint cases: whatever its checksum says, a checkpoint is checked for
its keys, shapes, dtypes and finite values before it is used; a link, a FIFO or a device is
refused before a byte is read; a predictor whose training went NaN is never marked done."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import torch

from coopuq.io import file_sha256
from coopuq.models.checkpoint import (
    CheckpointError,
    check_predictor,
    config_path,
    load_predictor,
    save_predictor,
)
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.policy import Actor, PolicyNetConfig
from coopuq.models.sogmp import PredictorConfig
from coopuq.pipeline.artifacts import ArtifactError, ArtifactStore
from coopuq.rl.checkpoint import (
    load_policy_state,
    load_training_state,
    save_policy,
    save_training_state,
)
from tests.time_limit import time_limit

TRAINED_AS = {"obs": "perception"}


def _rebless(weights: Path, state: dict) -> None:
    """Replace the weights with `state` and re-make the checksum beside them."""
    torch.save(state, weights)
    meta_path = weights.with_suffix(".json")
    meta = json.loads(meta_path.read_text())
    meta["sha256"] = file_sha256(weights)
    meta_path.write_text(json.dumps(meta))


@pytest.fixture
def predictor(tmp_path) -> Path:
    torch.manual_seed(0)
    model = CooperativePredictor(PredictorConfig.smoke(), "none", "none")
    return save_predictor(model, tmp_path / "model.pt", trained_as="none")


def test_a_predictor_with_nan_weights_is_refused_and_never_marked_done(predictor, tmp_path):
    state = torch.load(predictor, weights_only=True)
    key = next(iter(state))
    state[key] = torch.full_like(state[key], float("nan"))
    _rebless(predictor, state)
    with pytest.raises(CheckpointError, match=f"{key} holds NaN or infinite weights"):
        load_predictor(predictor, PredictorConfig.smoke(), "none")
    assert check_predictor(predictor.parent) == [f"{predictor}: holds NaN or infinite values"]

    store = ArtifactStore(tmp_path / "cache")

    def train(out: Path) -> None:  # what a run with predictor.kl_weight=nan leaves
        (out / "model.pt").write_bytes(predictor.read_bytes())
        config_path(out / "model.pt").write_bytes(config_path(predictor).read_bytes())

    with pytest.raises(ArtifactError, match="fails its check .*NaN or infinite"):
        store.get_or_build("predictor-none-x", {}, train, check=check_predictor)
    assert not store.is_done("predictor-none-x")


@pytest.fixture
def policy(tmp_path) -> tuple[Path, Actor]:
    torch.manual_seed(0)
    actor = Actor(PolicyNetConfig.smoke())
    return save_policy(tmp_path / "policy.pt", actor, TRAINED_AS), actor


def _changed(state: dict, how: str) -> dict:
    state = dict(state)
    key = next(iter(state))
    if how == "extra":
        state["smuggled.weight"] = torch.zeros(10**3)
    elif how == "missing":
        del state[key]
    elif how == "shape":
        state[key] = torch.zeros(*state[key].shape, 2)
    elif how == "dtype":
        state[key] = state[key].double()
    elif how == "nan":
        state[key] = torch.full_like(state[key], float("inf"))
    return state


@pytest.mark.parametrize(
    "how, needle",
    [
        ("extra", "weights do not fit the policy (extra ['smuggled.weight'])"),
        ("missing", "weights do not fit the policy (missing ["),
        ("shape", "weights do not fit the policy: "),
        ("dtype", "torch.float64"),
        ("nan", "holds NaN or infinite values"),
    ],
)
def test_a_policy_checkpoint_that_does_not_fit_the_actor_is_one_line(policy, how, needle):
    path, actor = policy
    _rebless(path, _changed(torch.load(path, weights_only=True), how))
    with time_limit(10), pytest.raises(CheckpointError) as info:
        load_policy_state(path, TRAINED_AS, actor.state_dict())
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_a_symlinked_checkpoint_is_refused_in_one_line(policy, predictor, tmp_path):
    path, actor = policy
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    for original in (path, predictor):
        link = elsewhere / original.name
        os.replace(original, link)
        original.symlink_to(link)
    with pytest.raises(CheckpointError, match="the checkpoint is a symbolic link"):
        load_policy_state(path, TRAINED_AS, actor.state_dict())
    with pytest.raises(CheckpointError, match="the checkpoint is a symbolic link"):
        load_predictor(predictor, PredictorConfig.smoke(), "none")


def test_a_fifo_as_the_training_checkpoint_is_refused_without_hanging(tmp_path):
    save_training_state(tmp_path, 1, {"w": torch.zeros(3)}, {})
    weights = tmp_path / "iter-000001.pt"
    weights.unlink()
    os.mkfifo(weights)
    with time_limit(5), pytest.raises(CheckpointError, match="the checkpoint is a FIFO"):
        load_training_state(tmp_path, {})


def test_a_training_state_with_nan_is_refused(tmp_path):
    save_training_state(tmp_path, 1, {"w": torch.tensor([1.0, float("nan")])}, {})
    with pytest.raises(CheckpointError, match="holds NaN or infinite values"):
        load_training_state(tmp_path, {})
