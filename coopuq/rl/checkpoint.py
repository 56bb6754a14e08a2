"""Policy checkpoints that cannot run code: tensors and numbers in `.pt`, the config in `.json`.

Two kinds, both read with `torch.load(weights_only=True)` after the sha256 the JSON records:

- the training state, `checkpoints/iter-NNNNNN.{pt,json}` (actor, critic, both optimisers,
  the value normalisers, the Lagrange multiplier, the RNG state, the iteration), written at
  iteration boundaries; `checkpoints/latest.json` names the newest complete one and is
  written last, so a run killed while saving resumes from the one before;
- the trained policy, `policy.{pt,json}`: the actor's weights and what it was trained as
  (network widths, observation variant, cooperation), which the navigation job loads.

A checkpoint whose recorded config differs from the run's is refused with the differences;
one that is a symbolic link or not a regular file, holds NaN or infinite values, or (the
trained policy) other keys or shapes than the actor's is refused in one line, whatever its
checksum says (coopuq.models.checkpoint).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import torch

from coopuq.io import file_sha256, write_bytes_atomic, write_json_atomic
from coopuq.models.checkpoint import (
    CheckpointError,
    CheckpointMismatchError,
    _differences,
    check_finite,
    check_state,
    read_meta,
    read_verified,
)

TRAINING_FORMAT = "coopuq-policy-training"
POLICY_FORMAT = "coopuq-policy"
FORMAT_VERSION = 1
LATEST = "latest.json"
KEEP = 2  # training checkpoints kept (the newest and the one before)


def _write(path: Path, state: dict, meta: dict, fmt: str) -> Path:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    write_bytes_atomic(path, buffer.getvalue(), owner="checkpoint")
    meta = {"format": fmt, "version": FORMAT_VERSION, "weights": path.name, **meta}
    meta["sha256"] = file_sha256(path)
    write_json_atomic(path.with_suffix(".json"), meta, owner="checkpoint")
    return path


def _read(path: Path, fmt: str) -> tuple[dict, dict]:
    """(meta, state) of a checkpoint written by `_write`, or a one-line CheckpointError."""
    meta_path = path.with_suffix(".json")
    if not meta_path.exists() and not meta_path.is_symlink():
        raise CheckpointError(f"{meta_path}: no such checkpoint config")
    meta = read_meta(meta_path)
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise CheckpointError(f"{meta_path}: not a {fmt} checkpoint")
    if meta.get("version") != FORMAT_VERSION:
        raise CheckpointError(f"{meta_path}: format version {meta.get('version')!r}")
    weights = path.with_name(Path(str(meta.get("weights"))).name)
    state = read_verified(weights, meta.get("sha256"))
    if not isinstance(state, dict):
        raise CheckpointError(f"{weights}: not a dict of tensors")
    check_finite(weights, state)
    return meta, state


def _check_config(path: Path, saved, wanted: dict) -> None:
    wanted = json.loads(json.dumps(wanted))  # as the JSON beside the weights holds it (lists)
    diff = _differences(saved if isinstance(saved, dict) else {}, wanted)
    if diff:
        raise CheckpointMismatchError(
            f"{path}: checkpoint does not match the config: " + "; ".join(diff)
        )


def save_training_state(directory: Path, iteration: int, state: dict, config: dict) -> Path:
    """Write the state after `iteration` iterations, point latest.json at it, prune old ones."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"iter-{iteration:06d}.pt"
    _write(path, state, {"iteration": iteration, "config": config}, TRAINING_FORMAT)
    write_json_atomic(directory / LATEST, {"checkpoint": path.name}, owner="checkpoint")
    kept = sorted(directory.glob("iter-*.pt"))[:-KEEP]
    for old in kept:
        old.with_suffix(".json").unlink(missing_ok=True)
        old.unlink(missing_ok=True)
    return path


def load_training_state(directory: Path, config: dict) -> tuple[int, dict] | None:
    """(iteration, state) of the newest checkpoint in `directory`, None if there is none;
    refused if it was written by a run with another config."""
    latest = Path(directory) / LATEST
    if not latest.is_file():
        return None
    try:
        name = read_meta(latest)["checkpoint"]
    except (KeyError, TypeError) as err:
        raise CheckpointError(f"{latest}: not a checkpoint pointer ({err})") from None
    path = Path(directory) / Path(str(name)).name
    meta, state = _read(path, TRAINING_FORMAT)
    _check_config(path, meta.get("config"), config)
    return int(meta["iteration"]), state


def save_policy(path: Path, actor: torch.nn.Module, trained_as: dict) -> Path:
    """The trained actor's weights, and what it was trained as (widths, observation, ...)."""
    state = {k: v.detach().cpu().contiguous() for k, v in actor.state_dict().items()}
    return _write(Path(path), state, {"trained_as": trained_as}, POLICY_FORMAT)


def load_policy_state(path: Path, trained_as: dict, expected: dict | None = None) -> dict:
    """The actor state dict saved at `path`, refused if it was trained as something else or,
    given `expected` (the actor's own state dict), holds other keys, shapes or dtypes."""
    path = Path(path)
    if not path.is_file() and not path.is_symlink():
        raise FileNotFoundError(f"{path}: no such policy checkpoint")
    meta, state = _read(path, POLICY_FORMAT)
    _check_config(path, meta.get("trained_as"), trained_as)
    if expected is None:
        if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
            raise CheckpointError(f"{path}: not a state dict of tensors")
        return state
    return check_state(path, state, expected, "the policy")
