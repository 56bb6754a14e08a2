"""Predictor checkpoints that cannot run code: weights in `model.pt`, config in `model.json`.

`model.pt` holds only the predictor's state dict (tensors under string keys), written with
`torch.save` and read with `torch.load(weights_only=True)`, which refuses any pickle that
would build other objects or call functions. `model.json` beside it holds what the weights
were trained as (predictor widths, fusion mode) and the sha256 of `model.pt`, so a changed or
truncated file is refused before it is unpickled at all. Nothing here imports Lightning:
loading a predictor needs only torch and the model classes.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import pickle
import re
import warnings
import zipfile
from pathlib import Path

import torch

from coopuq.io import file_sha256, write_bytes_atomic, write_json_atomic
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig, with_variant_defaults

CHECKPOINT = "model.pt"
FORMAT = "coopuq-predictor"
FORMAT_VERSION = 1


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


def _differences(saved: dict, wanted: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key, "<missing>"), wanted.get(key, "<missing>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b and not (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b)):
            out.append(f"{prefix}{key}: checkpoint {a!r}, config {b!r}")
    return out


def _read_config(path: Path) -> dict:
    meta_path = config_path(path)
    if not meta_path.is_file():
        raise CheckpointError(
            f"{path}: no {meta_path.name} beside it; only coopuq weights-only checkpoints are "
            "loaded (a Lightning .ckpt or other pickle could run code): retrain to make one"
        )
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{meta_path}: not valid JSON ({err})") from None
    except OSError as err:
        raise CheckpointError(f"{meta_path}: cannot be read ({err.strerror or err})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{meta_path}: not a coopuq predictor config")
    if meta.get("version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{meta_path}: checkpoint format version {meta.get('version')!r}, "
            f"this coopuq reads version {FORMAT_VERSION}"
        )
    return meta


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


def load_weights_only(path: Path):
    """`torch.load(path, weights_only=True)`: tensors, numbers and containers only, or a
    one-line CheckpointError (a pickle that would build other objects or call functions is
    refused before anything runs)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. "Detected pickle protocol 4"
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        raise CheckpointError(
            f"{path}: refused: not a weights-only checkpoint ({_unpickler_detail(err)}); "
            "loading it could run code"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, ValueError, OSError) as err:
        first = next(iter(str(err).strip().splitlines()), "") or type(err).__name__
        raise CheckpointError(f"{path}: unreadable checkpoint ({first})") from None


def _read_weights(path: Path, sha256) -> dict:
    try:
        digest = file_sha256(path)
    except OSError as err:
        raise CheckpointError(f"{path}: cannot be read ({err.strerror or err})") from None
    if digest != sha256:
        raise CheckpointError(
            f"{path}: checksum mismatch ({config_path(path).name} records "
            f"{str(sha256)[:12]}…, file {digest[:12]}…): the file changed or is truncated"
        )
    state = load_weights_only(path)
    if not isinstance(state, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise CheckpointError(f"{path}: not a state dict of tensors")
    return state


def load_predictor(path: Path, predictor: PredictorConfig, fusion: str) -> CooperativePredictor:
    """The predictor saved at `path` (in eval mode), refusing a checkpoint trained with another
    predictor config or fusion mode, a damaged one, and any that is not weights-only."""
    path = Path(path)
    if not path.is_file():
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
    state = _read_weights(path, meta.get("sha256"))
    model = CooperativePredictor(predictor, fusion, "none")
    try:
        model.load_state_dict(state)
    except RuntimeError as err:
        first = str(err).strip().splitlines()[0]
        raise CheckpointError(f"{path}: weights do not fit the predictor ({first})") from None
    return model.eval()
