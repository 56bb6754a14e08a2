"""Training checkpoints: round trip, atomic pointer, pruning, and refusing what could run code."""

import io
import json
import pickle

import pytest
import torch

from coopuq.models.checkpoint import CheckpointError, CheckpointMismatchError
from coopuq.rl.checkpoint import (
    load_policy_state,
    load_training_state,
    save_policy,
    save_training_state,
)


def state(i):
    opt = torch.optim.Adam(torch.nn.Linear(2, 2).parameters())
    return {
        "iteration": torch.tensor(i),
        "w": torch.full((3,), float(i)),
        "optim": opt.state_dict(),
    }


def test_the_newest_state_comes_back_and_older_ones_are_pruned(tmp_path):
    for i in (1, 2, 3):
        save_training_state(tmp_path, i, state(i), {"lr": 0.1})
    iteration, loaded = load_training_state(tmp_path, {"lr": 0.1})
    assert iteration == 3 and loaded["w"].tolist() == [3.0] * 3
    assert sorted(p.name for p in tmp_path.glob("iter-*.pt")) == [
        "iter-000002.pt",
        "iter-000003.pt",
    ]


def test_no_checkpoint_is_none(tmp_path):
    assert load_training_state(tmp_path, {}) is None


def test_a_checkpoint_of_another_config_is_refused_with_the_difference(tmp_path):
    save_training_state(tmp_path, 1, state(1), {"lr": 0.1, "net": {"gru": 64}})
    with pytest.raises(CheckpointMismatchError, match=r"net.gru: checkpoint 64, config 32"):
        load_training_state(tmp_path, {"lr": 0.1, "net": {"gru": 32}})


def test_a_changed_file_is_refused(tmp_path):
    path = save_training_state(tmp_path, 1, state(1), {})
    path.write_bytes(path.read_bytes()[:-10])
    with pytest.raises(CheckpointError, match="checksum mismatch"):
        load_training_state(tmp_path, {})


class Boom:
    def __reduce__(self):
        return (print, ("this ran",))


def test_a_pickle_that_runs_code_is_refused_even_with_a_matching_checksum(tmp_path, capsys):
    path = save_training_state(tmp_path, 1, state(1), {})
    buffer = io.BytesIO()
    torch.save({"w": Boom()}, buffer)
    path.write_bytes(buffer.getvalue())
    meta = json.loads(path.with_suffix(".json").read_text())
    import hashlib

    meta["sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="refused: not a weights-only checkpoint"):
        load_training_state(tmp_path, {})
    assert "this ran" not in capsys.readouterr().out


def test_a_kill_before_the_pointer_is_written_leaves_the_previous_checkpoint(tmp_path):
    save_training_state(tmp_path, 1, state(1), {})
    (tmp_path / "iter-000002.pt").write_bytes(b"half written")  # no json, no pointer update
    iteration, _ = load_training_state(tmp_path, {})
    assert iteration == 1


def test_policy_weights_round_trip_and_refuse_another_training(tmp_path):
    actor = torch.nn.Linear(3, 2)
    path = save_policy(tmp_path / "policy.pt", actor, {"obs": "perception", "convs": (8, 8)})
    # a config's tuples come back from the JSON as lists: still the same training
    loaded = load_policy_state(path, {"obs": "perception", "convs": (8, 8)})
    assert torch.equal(loaded["weight"], actor.weight)
    with pytest.raises(CheckpointMismatchError, match="obs: checkpoint 'perception'"):
        load_policy_state(path, {"obs": "uncertainty", "convs": (8, 8)})
    with pytest.raises(FileNotFoundError, match="no such policy checkpoint"):
        load_policy_state(tmp_path / "missing.pt", {})
    assert pickle  # the module is used by the refusal test above
