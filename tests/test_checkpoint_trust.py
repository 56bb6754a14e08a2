"""Loading a checkpoint never runs code: weights-only `model.pt` with its config in JSON.

Every malicious file here would create a marker file if it were unpickled with plain pickle;
each test asserts the refusal (one line, naming the file) and that the marker never appears.
"""

import dataclasses
import json
import os
import pickle
import re
from pathlib import Path

import pytest
import torch

from coopuq.io import file_sha256
from coopuq.models.checkpoint import (
    CheckpointError,
    CheckpointMismatchError,
    config_path,
    load_predictor,
    save_predictor,
)
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.report.__main__ import main as report_main

PACKAGE = Path(__file__).resolve().parents[1] / "coopuq"


class _RunsShell:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _OpensFile:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _saved(tmp_path: Path) -> Path:
    torch.manual_seed(0)
    model = CooperativePredictor(PredictorConfig.smoke(), "none", "none")
    return save_predictor(model, tmp_path / "model.pt", trained_as="none")


def _plant(path: Path, payload) -> None:
    """Replace the weights with `payload` and make model.json vouch for it, as an attacker
    who can write both files would."""
    torch.save(payload, path)
    meta = json.loads(config_path(path).read_text())
    meta["sha256"] = file_sha256(path)
    config_path(path).write_text(json.dumps(meta))


def _one_line(err: Exception) -> str:
    text = str(err)
    assert "\n" not in text
    return text


@pytest.mark.parametrize("gadget", [_RunsShell, _OpensFile])
@pytest.mark.parametrize("how", ["torch.save", "pickle"])
def test_a_malicious_checkpoint_is_refused_without_running(tmp_path, gadget, how):
    path = _saved(tmp_path)
    marker = tmp_path / "PWNED"
    payload = {"backbone.weight": gadget(marker)}
    if how == "torch.save":
        _plant(path, payload)
    else:
        path.write_bytes(pickle.dumps(payload))
        meta = json.loads(config_path(path).read_text())
        meta["sha256"] = file_sha256(path)
        config_path(path).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError) as info:
        load_predictor(path, PredictorConfig.smoke(), "none")
    msg = _one_line(info.value)
    assert msg.startswith(f"{path}: refused: not a weights-only checkpoint")
    assert "could run code" in msg and "weights_only` set to `False`" not in msg
    assert not marker.exists()


def test_a_lightning_style_ckpt_without_its_json_is_refused(tmp_path):
    marker = tmp_path / "PWNED"
    ckpt = tmp_path / "model.ckpt"
    torch.save({"state_dict": {}, "hyper_parameters": _RunsShell(marker)}, ckpt)
    with pytest.raises(CheckpointError, match=r"model\.ckpt: no model\.json beside it") as info:
        load_predictor(ckpt, PredictorConfig.smoke(), "none")
    _one_line(info.value)
    assert not marker.exists()


def test_a_changed_or_truncated_checkpoint_is_refused_before_unpickling(tmp_path):
    path = _saved(tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="checksum mismatch .*changed or is truncated"):
        load_predictor(path, PredictorConfig.smoke(), "none")
    # even when model.json vouches for the truncated file, it is one line, not a traceback
    meta = json.loads(config_path(path).read_text())
    meta["sha256"] = file_sha256(path)
    config_path(path).write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="unreadable checkpoint") as info:
        load_predictor(path, PredictorConfig.smoke(), "none")
    _one_line(info.value)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("{not json", "model.json: not valid JSON"),
        ("[1, 2]", "model.json: not a coopuq predictor config"),
        ('{"format": "coopuq-predictor", "version": 99}', "format version 99"),
    ],
)
def test_a_bad_model_json_is_one_line(tmp_path, text, needle):
    path = _saved(tmp_path)
    config_path(path).write_text(text)
    with pytest.raises(CheckpointError, match=re.escape(needle)) as info:
        load_predictor(path, PredictorConfig.smoke(), "none")
    _one_line(info.value)


def test_weights_of_another_shape_are_refused(tmp_path):
    path = _saved(tmp_path)
    _plant(path, {"backbone.nothing": torch.zeros(3)})
    with pytest.raises(CheckpointError, match="weights do not fit the predictor"):
        load_predictor(path, PredictorConfig.smoke(), "none")
    with pytest.raises(CheckpointMismatchError, match="fusion: checkpoint 'none', config 'early'"):
        load_predictor(path, PredictorConfig.smoke(), "early")


def test_same_weights_same_bytes(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    assert _saved(tmp_path / "a").read_bytes() == _saved(tmp_path / "b").read_bytes()


def _sweep_job(fusion: str, checkpoint: Path) -> dict:
    cond = {m: {"mean": [0.5] * 5, "std": [0.0] * 5} for m in ("ssim", "wmse", "iou")}
    conds = {"no_delay": cond} | ({} if fusion == "none" else {"delay": cond, "noise": cond})
    return {
        "job": "predict",
        "fusion": fusion,
        "rows": [
            {
                "cooperation": fusion,
                "aggregate": "none",
                "conditions": conds,
                "fps": 1.0,
                "fps_std": 0.0,
                "bandwidth_MBps": None,
            }
        ],
        "dataset": str(checkpoint.parent / "no-dataset"),
        "checkpoint": str(checkpoint),
        "predictor": dataclasses.asdict(PredictorConfig.smoke()),
    }


def test_report_refuses_a_malicious_checkpoint_named_by_a_sweep(tmp_path, capsys):
    """A sweep's metrics.json names checkpoints that `coopuq.report` loads for Fig. 4."""
    marker = tmp_path / "PWNED"
    good = _saved(tmp_path)
    evil_dir = tmp_path / "evil"
    evil_dir.mkdir()
    evil = save_predictor(
        CooperativePredictor(PredictorConfig.smoke(), "early", "none"),
        evil_dir / "model.pt",
        trained_as="early",
    )
    _plant(evil, {"w": _RunsShell(marker)})
    sweep = tmp_path / "sweep"
    for name, job in (("0-none", _sweep_job("none", good)), ("1-early", _sweep_job("early", evil))):
        (sweep / name).mkdir(parents=True)
        (sweep / name / "metrics.json").write_text(json.dumps(job))
    assert report_main([str(sweep)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("coopuq.report: error: ")
    assert f"{evil}: refused: not a weights-only checkpoint" in err[0]
    assert not marker.exists() and not (sweep / "fig4.png").exists()
    # the same sweep naming an old Lightning .ckpt: refused, not unpickled
    job = _sweep_job("early", tmp_path / "old" / "model.ckpt")
    (tmp_path / "old").mkdir()
    torch.save({"hyper_parameters": _OpensFile(marker)}, tmp_path / "old" / "model.ckpt")
    (sweep / "1-early" / "metrics.json").write_text(json.dumps(job))
    assert report_main([str(sweep)]) == 2
    assert "no model.json beside it" in capsys.readouterr().err
    assert not marker.exists()


def test_report_names_a_broken_metrics_json(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text('{"job": "predict", "fusion": ')
    assert report_main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "metrics.json: not valid JSON" in err[0]
    assert not (tmp_path / "table1.md").exists()


def test_nothing_in_the_package_unpickles():
    """No loader in coopuq may unpickle: torch.load is weights-only, YAML is safe_load, and
    there is no pickle.load or allow_pickle."""
    risky = re.compile(
        r"weights_only\s*=\s*False|pickle\.loads?\(|yaml\.load\(|yaml\.unsafe_load|"
        r"allow_pickle\s*=\s*True|load_from_checkpoint|dill\.|cloudpickle|joblib\.load"
    )
    hits = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        hits += [f"{path.name}: {m.group(0)}" for m in risky.finditer(text)]
        for m in re.finditer(r"torch\.load\((?P<args>[^)]*)\)", text):
            if "weights_only=True" not in m.group("args"):
                hits.append(f"{path.name}: torch.load without weights_only=True")
    assert hits == []
