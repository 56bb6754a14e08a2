"""Issue 19 §5, the report cases: `python -m coopuq.report` on malformed metrics (a number
for a checkpoint path, absurd nesting), a garbage Fig. 5 recording, `--window` past the test
split: one line each, never a traceback."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from coopuq.models.checkpoint import save_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.report.__main__ import main as report_main
from coopuq.report.fig5_sweep import load_frames
from coopuq.report.figures import fig4
from tests.dataset_fixtures import shared_tiny


def _job(fusion: str, **fields) -> dict:
    return {
        "job": "predict",
        "fusion": fusion,
        "checkpoint": "model.pt",
        "dataset": "data",
        "predictor": dataclasses.asdict(PredictorConfig.smoke()),
        "_path": f"{fusion}/metrics.json",
        **fields,
    }


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("checkpoint", 7, "none/metrics.json: checkpoint must be a path, got 7"),
        ("dataset", ["a"], "none/metrics.json: dataset must be a path, got ['a']"),
        ("predictor", "big", "predictor must be a mapping of predictor options"),
        ("predictor", {"width": 3}, "predictor: PredictorConfig.__init__() got an unexpected"),
    ],
)
def test_fig4_refuses_malformed_job_fields_in_one_line(tmp_path, field, value, needle):
    with pytest.raises(ValueError) as info:
        fig4(_job("none", **{field: value}), _job("early"), tmp_path / "fig4.png")
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_the_report_on_deeply_nested_metrics_is_one_line(tmp_path, capsys):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text("[" * 100_000 + "]" * 100_000)
    assert report_main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not valid JSON (ValueError)" in err[0]


@pytest.mark.parametrize(
    "content",
    ["[1, 2]", '{"states": 5}', '{"states": [{"obstacles": 3}]}', "{" * 50_000 + "}" * 50_000],
)
def test_a_garbage_fig5_recording_is_one_line(tmp_path, content):
    (tmp_path / "fig5_episode.json").write_text(content)
    with pytest.raises(ValueError) as info:
        load_frames(tmp_path, "title")
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'fig5_episode.json'}: not a Fig. 5 episode")
    assert "\n" not in message


@pytest.mark.slow  # trains nothing, but opens a dataset and two predictors (~3 s)
def test_a_window_past_the_test_split_is_one_line(tmp_path_factory, tmp_path):
    root = shared_tiny(tmp_path_factory)
    jobs = {}
    for fusion in ("none", "early"):
        torch.manual_seed(0)
        model = CooperativePredictor(PredictorConfig.smoke(), fusion, "none")
        (tmp_path / fusion).mkdir()
        ckpt = save_predictor(model, tmp_path / fusion / "model.pt", trained_as=fusion)
        jobs[fusion] = _job(fusion, checkpoint=str(ckpt), dataset=str(root))
    with pytest.raises(ValueError, match=r"--window 1000000000: the test split of .* has \d+"):
        fig4(jobs["none"], jobs["early"], tmp_path / "fig4.png", window=10**9)
    assert not (tmp_path / "fig4.png").exists()


def test_metrics_json_fields_are_read_as_json(tmp_path):
    """A sweep whose metrics name no prediction job is refused naming what was left out."""
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "metrics.json").write_text(json.dumps({"job": 3}))
    assert report_main([str(tmp_path)]) == 2
    assert not list(Path(tmp_path).glob("*.md"))
