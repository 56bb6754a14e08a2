"""Predictor checkpoints that cannot run code: weights in `model.pt`, config in `model.json`.

`model.pt` holds only the predictor's state dict (tensors under string keys), written with
`torch.save` and read with `torch.load(weights_only=True)`, which refuses any pickle that
would build other objects or call functions. `model.json` beside it holds what the weights
were trained as (predictor widths, fusion mode) and the sha256 of `model.pt`, so a changed or
truncated file is refused before it is unpickled at all. Whatever the checksum says, what a
checkpoint holds is checked before it is used: the keys, shapes and dtypes the model expects,
and finite values (`check_state`). A checkpoint or its JSON that is a symbolic link, a FIFO, a
device or larger than `MAX_BYTES` is refused before a byte is read. Nothing here imports
Lightning: loading a predictor needs only torch and the model classes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import pickle
import re
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path

import torch

from coopuq.io import file_sha256, read_bytes, write_bytes_atomic, write_json_atomic
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig, with_variant_defaults

CHECKPOINT = "model.pt"
FORMAT = "coopuq-predictor"
FORMAT_VERSION = 1
MAX_BYTES = 1 << 30  # the paper's predictor is 3 MB, its policy under 1 MB


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded safely (damaged, foreign or not weights-only)."""


class CheckpointMismatchError(CheckpointError):
    """A checkpoint trained with another config than the one asked for."""


def config_path(checkpoint: Path) -> Path:
    """`model.json` for `model.pt`."""
    return Path(checkpoint).with_suffix(".json")


def save_predictor(model: CooperativePredictor, path: Path, trained_as: str) -> Path:
    """Write `model`'s weights to `path` and its config to `path` with a `.json` suffix.

    The weights are serialised in memory first, so the archive's inner names do not depend on
    the temporary file name (same weights, same bytes)."""
    path = Path(path)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    buffer = io.BytesIO()
    torch.save(state, buffer)
    write_bytes_atomic(path, buffer.getvalue(), owner="checkpoint")
    write_json_atomic(
        config_path(path),
        {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "weights": path.name,
            "sha256": file_sha256(path),
            "predictor": dataclasses.asdict(model.cfg),
            "fusion": trained_as,
        },
        owner="checkpoint",
    )
    return path


def _differences(
    saved: dict, wanted: dict, prefix: str = "", saved_as: str = "checkpoint"
) -> list[str]:
    """`key: <saved_as> A, config B` for every leaf where two nested config dicts differ."""
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key, "<missing>"), wanted.get(key, "<missing>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.", saved_as)
        elif a != b and not (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b)):
            out.append(f"{prefix}{key}: {saved_as} {a!r}, config {b!r}")
    return out


def _read_config(path: Path) -> dict:
    meta_path = config_path(path)
    if not meta_path.is_file():
        raise CheckpointError(
            f"{path}: no {meta_path.name} beside it; only coopuq weights-only checkpoints are "
            "loaded (a Lightning .ckpt or other pickle could run code): retrain to make one"
        )
    meta = read_meta(meta_path)
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{meta_path}: not a coopuq predictor config")
    if meta.get("version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{meta_path}: checkpoint format version {meta.get('version')!r}, "
            f"this coopuq reads version {FORMAT_VERSION}"
        )
    return meta


def read_checkpoint_bytes(path: Path, what: str = "the checkpoint") -> bytes:
    """The bytes of a checkpoint file: a regular file (not a link) of at most MAX_BYTES, or a
    one-line CheckpointError naming it."""
    try:
        return read_bytes(path, MAX_BYTES, follow=False, what=what)
    except ValueError as err:  # coopuq.io.UnsafeFileError
        raise CheckpointError(str(err)) from None
    except OSError as err:
        raise CheckpointError(f"{path}: cannot be read ({err.strerror or err})") from None


def read_meta(path: Path):
    """The JSON beside a checkpoint, read as `read_checkpoint_bytes` reads weights."""
    data = read_checkpoint_bytes(path, what="the checkpoint's config")
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as err:
        raise CheckpointError(f"{path}: not valid JSON ({type(err).__name__})") from None


def check_state(
    path: Path, state: dict, expected: Mapping[str, torch.Tensor], what: str = "the model"
) -> dict:
    """`state` if it holds exactly the tensors of `expected` (a module's state dict): the same
    keys, shapes and dtypes, and finite values; else a one-line CheckpointError."""
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise CheckpointError(f"{path}: not a state dict of tensors")
    missing, extra = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or extra:
        parts = [f"missing {missing[:3]}" if missing else "", f"extra {extra[:3]}" if extra else ""]
        raise CheckpointError(
            f"{path}: weights do not fit {what} ({', '.join(p for p in parts if p)})"
        )
    for key, want in expected.items():
        have = state[key]
        if have.shape != want.shape or have.dtype != want.dtype:
            raise CheckpointError(
                f"{path}: weights do not fit {what}: {key} is {have.dtype} {tuple(have.shape)}, "
                f"it expects "
                f"{want.dtype} {tuple(want.shape)}"
            )
        if have.is_floating_point() and not bool(torch.isfinite(have).all()):
            raise CheckpointError(f"{path}: {key} holds NaN or infinite weights")
    return state


def check_finite(path: Path, state) -> None:
    """Every floating tensor in the (nested) checkpoint `state` is finite."""
    if isinstance(state, torch.Tensor):
        if state.is_floating_point() and not bool(torch.isfinite(state).all()):
            raise CheckpointError(f"{path}: holds NaN or infinite values")
    elif isinstance(state, dict):
        for value in state.values():
            check_finite(path, value)
    elif isinstance(state, (list, tuple)):
        for value in state:
            check_finite(path, value)
    elif isinstance(state, float) and not math.isfinite(state):
        raise CheckpointError(f"{path}: holds NaN or infinite values")


def _unpickler_detail(err: Exception) -> str:
    """What torch's weights-only unpickler refused, without its advice to unpickle anyway."""
    text = str(err)
    found = re.search(r"GLOBAL ([\w.]+)", text)
    if found:
        return f"it calls or builds {found.group(1)}"
    found = re.search(r"Unsupported operand (\d+)", text)
    if found:
        return f"pickle opcode {found.group(1)} is not allowed"
    return "content other than tensors"


def load_weights_only(path: Path, data: bytes | None = None):
    """`torch.load(path, weights_only=True)` (of `data`, the file's bytes, when given):
    tensors, numbers and containers only, or a one-line CheckpointError (a pickle that would
    build other objects or call functions is refused before anything runs)."""
    if data is None:
        data = read_checkpoint_bytes(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. "Detected pickle protocol 4"
            buffer = io.BytesIO(data)
            return torch.load(buffer, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        raise CheckpointError(
            f"{path}: refused: not a weights-only checkpoint ({_unpickler_detail(err)}); "
            "loading it could run code"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, ValueError, OSError, TypeError) as err:
        first = next(iter(str(err).strip().splitlines()), "") or type(err).__name__
        raise CheckpointError(f"{path}: unreadable checkpoint ({first})") from None


def read_verified(path: Path, sha256):
    """What the checkpoint at `path` holds, read once: its bytes must match `sha256` (what its
    JSON records) before they are unpickled, weights-only."""
    data = read_checkpoint_bytes(path)
    digest = hashlib.sha256(data).hexdigest()
    if digest != sha256:
        raise CheckpointError(
            f"{path}: checksum mismatch ({config_path(path).name} records "
            f"{str(sha256)[:12]}…, file {digest[:12]}…): the file changed or is truncated"
        )
    return load_weights_only(path, data)


def load_predictor(path: Path, predictor: PredictorConfig, fusion: str) -> CooperativePredictor:
    """The predictor saved at `path` (in eval mode), refusing a checkpoint trained with another
    predictor config or fusion mode, a damaged one, and any that is not weights-only."""
    path = Path(path)
    if not path.is_file() and not path.is_symlink():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    meta = _read_config(path)
    wanted = {"predictor": dataclasses.asdict(predictor), "fusion": fusion}
    saved = {k: meta.get(k) for k in wanted}
    if isinstance(saved["predictor"], dict):  # saved before the variant fields existed
        saved["predictor"] = with_variant_defaults(saved["predictor"])
    diff = _differences(saved, wanted)
    if diff:
        raise CheckpointMismatchError(
            f"{path}: checkpoint does not match the config: " + "; ".join(diff)
        )
    state = read_verified(path, meta.get("sha256"))
    model = CooperativePredictor(predictor, fusion, "none")
    model.load_state_dict(check_state(path, state, model.state_dict(), "the predictor"))
    return model.eval()


def check_predictor(directory: Path) -> list[str]:
    """The problems of a freshly trained predictor's `model.pt` (NaN or infinite weights: a
    run whose loss went NaN), as the artifact cache's check: such a model is never marked
    done."""
    path = Path(directory) / CHECKPOINT
    try:
        meta = _read_config(path)
        check_finite(path, read_verified(path, meta.get("sha256")))
    except CheckpointError as err:
        return [str(err)]
    return []
