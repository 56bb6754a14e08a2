"""Bad job values are one line and exit 2 before anything runs; Ctrl-C is one line and 130.

These call `coopuq.run.main` in this process (Hydra parses the overrides from sys.argv as it
does for the console script); tests/test_cli.py runs the real command, Ctrl-C included.
"""

import sys
from pathlib import Path

import pytest

from coopuq import run as coopuq_run
from coopuq.jobs.episodes import EpisodesConfig, RenderConfig
from coopuq.lit.evaluate import EvalConfig
from coopuq.lit.train import TrainConfig


@pytest.fixture(autouse=True)
def _keep_torch_threads():
    """The predict job sets torch's thread count for the process; restore it."""
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


def main(monkeypatch, capsys, tmp_path: Path, *overrides: str) -> tuple[int, str]:
    """Run `python -m coopuq.run OVERRIDES` in-process; (exit status, stderr)."""
    argv = [
        "coopuq.run",
        "scale=smoke",
        f"cache_dir={tmp_path / 'cache'}",
        f"hydra.run.dir={tmp_path / 'run'}",
        *overrides,
    ]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as exit_info:
        coopuq_run.main()
    return exit_info.value.code, capsys.readouterr().err


def assert_refused(code: int, err: str, needle: str, tmp_path: Path) -> None:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("coopuq: error: "), err
    assert needle in lines[0]
    assert "Traceback" not in err
    # refused before anything ran: no cache entry, no metrics, no rendering
    assert not (tmp_path / "cache").exists()
    assert not list((tmp_path / "run").glob("*.json")) and not list(
        (tmp_path / "run").glob("*.gif")
    )


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["threads=0"], "threads must be a positive integer, got 0"),
        (["threads=-3"], "threads must be a positive integer, got -3"),
        (["threads=two"], "threads must be an integer, got 'two'"),
        (["seed=-1"], "seed must be an integer ≥ 0, got -1"),
        (["eval.seeds=[]"], "eval.seeds must be a non-empty list of seeds"),
        (["job=episodes", "episodes.count=-1"], "episodes.count must be a positive integer"),
        (["job=episodes", "episodes.render.episodes=-2"], "episodes.render.episodes must be a"),
        (["job=episodes", "scenario.num_pedestrians=[10,5]"], "num_pedestrians must be a range"),
        (["job=episodes", "episodes.policy=teleport"], "unknown policy 'teleport'"),
        (["job=episodes", "policy=astar"], "Could not find 'policy/astar'; choose one of:"),
        (["+train.bogus=1"], "unknown option train.bogus; train takes: accelerator, batch_size"),
        (["scale.train.max_steps=3"], "scale is one value with no options below it (scale=NAME"),
        (["fusion=early", "fusion.aggregates=[max]"], "fusion=early supports aggregate in"),
        (["predictor=huge"], "Could not find 'predictor/huge'; choose one of: demo, paper, smoke"),
        (["job=dance"], "unknown job 'dance'; known jobs: paper, predict, episodes"),
    ],
)
def test_bad_job_values_are_refused_before_anything_runs(
    monkeypatch, capsys, tmp_path, overrides, needle
):
    code, err = main(monkeypatch, capsys, tmp_path, *overrides)
    assert_refused(code, err, needle, tmp_path)


def test_a_config_group_choice_cannot_name_a_file_outside_the_configs(
    monkeypatch, capsys, tmp_path
):
    """Hydra resolves `scenario=../../x` as a path: any YAML on the disk would be loaded."""
    outside = tmp_path / "evil.yaml"
    outside.write_text("scenario: evil\nnum_robots: 1\n")
    rel = Path("..") / ".." / ".." / ".." / ".." / ".." / ".." / ".." / str(outside)[1:-5]
    code, err = main(monkeypatch, capsys, tmp_path, "job=episodes", f"scenario={rel}")
    assert_refused(code, err, "is not a config name; choose one of", tmp_path)
    assert "'test'" in err


def test_a_bad_logger_is_refused_even_when_the_checkpoint_is_cached(monkeypatch, capsys, tmp_path):
    """The logger only matters when training runs; it is still checked when nothing trains."""
    prepared = []
    monkeypatch.setattr("coopuq.jobs.predict.prepare", lambda job: prepared.append(job))
    code, err = main(monkeypatch, capsys, tmp_path, "train.logger=tensorboard")
    assert_refused(code, err, "train.logger must be csv, wandb or none", tmp_path)
    assert prepared == []


def test_mp4_without_ffmpeg_names_the_video_extra(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # not installed
    code, err = main(monkeypatch, capsys, tmp_path, "job=episodes", "episodes.render.format=mp4")
    assert_refused(code, err, "render.format=mp4 needs ffmpeg: pip install coopuq[video]", tmp_path)


def test_mp4_check_is_skipped_when_nothing_is_rendered(monkeypatch):
    from coopuq.jobs import episodes

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(ValueError, match=r"pip install coopuq\[video\]"):
        episodes.check_video_backend()
    assert not RenderConfig(enabled=False, format="mp4").active


@pytest.mark.parametrize("stage", ["prepare", "evaluate_metrics"])
def test_ctrl_c_in_a_job_is_one_line_and_exit_130(monkeypatch, capsys, tmp_path, stage):
    """Ctrl-C while building, training or evaluating (simulated here; the real signal during
    training is in tests/test_cli.py)."""

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    if stage == "evaluate_metrics":
        monkeypatch.setattr(
            "coopuq.jobs.predict.prepare",
            lambda job: (tmp_path, tmp_path / "model.pt", "dataset-x"),
        )
        monkeypatch.setattr("coopuq.jobs.predict.load_predictor", lambda *a: _Weights())
        monkeypatch.setattr("coopuq.jobs.predict.evaluation_data", lambda cfg, d: (d, ()))
    monkeypatch.setattr(f"coopuq.jobs.predict.{stage}", interrupted)
    code, err = main(monkeypatch, capsys, tmp_path)
    assert code == 130
    assert err.strip().splitlines() == ["coopuq: interrupted"]
    assert not (tmp_path / "run" / "metrics.json").exists()


class _Weights:
    def state_dict(self):
        from coopuq.models.cooperative import CooperativePredictor
        from coopuq.models.sogmp import PredictorConfig

        return CooperativePredictor(PredictorConfig.smoke(), "early", "none").state_dict()


@pytest.mark.parametrize(
    "cls, kwargs, needle",
    [
        (TrainConfig, {"lr": float("nan")}, "train.lr must be a finite number > 0"),
        (TrainConfig, {"lr": 0}, "train.lr must be a finite number > 0"),
        (TrainConfig, {"batch_size": 2.5}, "train.batch_size must be a positive integer"),
        (TrainConfig, {"max_time_s": -1}, "train.max_time_s must be a finite number > 0"),
        (TrainConfig, {"num_workers": -1}, "train.num_workers must be a non-negative integer"),
        (TrainConfig, {"devices": 0}, "train.devices must be a positive number of devices"),
        (TrainConfig, {"progress": "yes"}, "train.progress must be true or false"),
        (EvalConfig, {"samples": 0}, "eval.samples must be a positive integer"),
        (EvalConfig, {"seeds": (0, -1)}, "eval.seeds must be a non-negative integer, got -1"),
        (EvalConfig, {"windows": True}, "eval.windows must be a positive integer, got True"),
        (EvalConfig, {"pose_noise": -0.1}, "eval.pose_noise must be a finite number >= 0"),
        (TrainConfig, {"max_steps": 0}, "train.max_steps must be a positive integer, got 0"),
        (TrainConfig, {"logger": "tensorboard"}, "train.logger must be csv, wandb or none"),
        (EpisodesConfig, {"count": 0}, "episodes.count must be a positive integer, got 0"),
        (RenderConfig, {"size": 8}, "episodes.render.size must be an integer >= 32"),
        (RenderConfig, {"enabled": "no"}, "render.enabled must be true or false"),
    ],
)
def test_config_dataclasses_check_their_fields(cls, kwargs, needle):
    with pytest.raises(ValueError, match=needle.replace("[", r"\[").replace("(", r"\(")):
        cls(**kwargs)
    cls()  # the defaults are valid
