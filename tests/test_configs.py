"""The typed config: every option of every node can be overridden, bad ones are one line (in
process and through the CLI), the job registry, the sweep's reporters and the recipe keys."""

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from coopuq import typed_config
from coopuq.data.build import DatasetConfig
from coopuq.data.windows import WindowConfig
from coopuq.jobs.config import RunConfig, compose, to_run_config
from coopuq.jobs.predict import check as check_predict
from coopuq.jobs.registry import JOBS, job_named
from coopuq.lit.train import TrainConfig
from coopuq.models.sogmp import PredictorConfig
from coopuq.pipeline.recipes import artifact_config, dataset_recipe, predictor_recipe
from coopuq.report import callback
from coopuq.sim.scenarios import EnvConfig

OUT = "out_dir=/tmp/coopuq-test-configs"  # Hydra's run directory, which compose cannot know


def run_config(*overrides: str) -> RunConfig:
    return compose([OUT, *overrides])


@pytest.fixture(scope="module")
def smoke() -> RunConfig:
    return run_config("scale=smoke")


def test_any_training_option_is_overridden_from_the_command_line(smoke):
    cfg = run_config("scale=smoke", "train.max_steps=10", "train.lr=0.1")
    assert cfg.train.max_steps == 10 and cfg.train.lr == 0.1
    assert cfg.train.batch_size == 4  # the rest still comes from the preset
    assert smoke.train.lr == TrainConfig().lr  # no second set of defaults


def _leaves(schema, value, path=""):
    """(dotted key, value) of every scalar or list option under a config dataclass."""
    for f in dataclasses.fields(schema):
        child = getattr(value, f.name)
        if dataclasses.is_dataclass(child):
            yield from _leaves(type(child), child, f"{path}{f.name}.")
        elif isinstance(child, dict):
            for k, v in child.items():
                yield f"{path}{f.name}.{k}", v
        else:
            yield f"{path}{f.name}", child


def _override_value(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, (tuple, list)):
        return "[" + ",".join(_override_value(v) for v in value) + "]"
    if isinstance(value, str):
        return f"'{value}'"
    return repr(value)


def test_every_field_of_every_node_is_an_option(smoke):
    """Each field of the dataclasses behind the config (new ones included, with no YAML to
    write) is a key of the composed config: setting every one of them at once, to the value it
    has, composes and gives the same typed config."""
    overrides = [
        f"{key}={_override_value(value)}"
        for key, value in _leaves(RunConfig, smoke)
        if key != "out_dir"
    ]
    assert len(overrides) > 100 and "predictor.kernel=3" in overrides
    assert run_config("scale=smoke", *overrides) == smoke


def test_the_config_is_the_core_dataclasses_and_the_presets_their_classmethods(smoke):
    cfg = smoke
    assert cfg.predictor == PredictorConfig.smoke()
    assert run_config("scale=paper", "predictor=demo").predictor == PredictorConfig.demo()
    assert isinstance(cfg.dataset, DatasetConfig) and isinstance(cfg.dataset.env, EnvConfig)
    assert isinstance(cfg.window, WindowConfig)
    # tuple fields stay tuples (OmegaConf builds lists): the configs hash and compare as in code
    assert cfg.eval.seeds == (0,) and cfg.scenario.num_pedestrians == (7, 10)
    assert hash(cfg.scenario) == hash(dataclasses.replace(cfg.scenario))
    assert cfg.dataset.env.scenario == "train" and cfg.dataset.env.num_pedestrians == (10, 15)
    assert cfg.scenario.max_steps == 60 and cfg.episodes.render.size == 320  # the preset's


def _structured():
    """The schema alone as an editable DictConfig (no Hydra, no YAML): fast to check."""
    return typed_config.writable(OmegaConf.structured(RunConfig))


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("predictor.size", 30, "predictor.size must be a multiple of 4"),
        ("scenario.layouts", ["moon"], "scenario.layouts: unknown layout 'moon'"),
        ("dataset.env.num_pedestrians", [5, 1], "dataset.env.num_pedestrians must be a range"),
        ("dataset.episodes.train", -3, "dataset.episodes.train must be an integer ≥ 0, got -3"),
        ("episodes.render.size", 8, "episodes.render.size must be an integer >= 32"),
        ("train.lr", 0.0, "train.lr must be a finite number > 0, got 0.0"),
        ("dataset.seed", "${seed}", None),  # a copy of `seed` is named as `seed`
    ],
)
def test_a_refused_value_names_its_option_by_its_full_key(key, value, message):
    cfg = _structured()
    OmegaConf.update(cfg, key, value)
    if message is None:
        cfg.seed = -1
        message = "seed must be an integer ≥ 0, got -1"
    with pytest.raises(ValueError) as refused:
        to_run_config(cfg)
    assert str(refused.value).startswith(message)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("predictor.past", 3, "predictor.past (3) must equal dataset.past (5)"),
        ("window.fusion", "late", "window.fusion is set by fusion.mode; leave it out"),
        ("window.max_delay", 1, "window.max_delay is set by train.max_delay"),
    ],
)
def test_the_predict_job_refuses_nodes_that_disagree(key, value, message):
    cfg = _structured()
    OmegaConf.update(cfg, key, value)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_predict(to_run_config(cfg))


@pytest.mark.parametrize(
    "override, message",
    [
        ("train.bogus=1", "unknown option train.bogus; train takes: accelerator, batch_size,"),
        pytest.param(  # the same refusal path as above; in-process tests cover the type
            "train.lr=abc", "train.lr must be a float, got 'abc'", marks=pytest.mark.slow
        ),
    ],
)
def test_unknown_key_and_wrong_type_are_one_line_with_exit_2_through_the_cli(
    tmp_path, override, message
):
    r = subprocess.run(
        [sys.executable, "-m", "coopuq.run", "scale=smoke", override, f"cache_dir={tmp_path}"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"coopuq: error: {message}"), r.stderr
    assert not list(tmp_path.iterdir())  # nothing ran: no run directory, no cache


def test_a_dataset_build_composes_its_config_without_torch(tmp_path):
    """`coopuq-dataset build` reads only the dataset nodes: its schema is torch-free."""
    code = (
        "import sys; from coopuq.data.cli import _compose_build; "
        "cfg = _compose_build(['scale=smoke', 'seed=3']); "
        "assert cfg.out_dir == 'runs/datasets/smoke-seed3' and cfg.dataset.steps == 60; "
        "assert 'torch' not in sys.modules, 'torch imported'"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr


def test_the_registry_names_the_known_jobs_for_an_unknown_one():
    with pytest.raises(
        ValueError, match="unknown job 'dance'; known jobs: paper, predict, episodes"
    ):
        job_named("dance")
    with pytest.raises(ValueError, match="unknown job 'dance'; known jobs"):
        RunConfig(job="dance")
    schema = {f.name: f.type for f in dataclasses.fields(RunConfig)}
    for name, job in JOBS.items():
        assert job_named(name) is job and callable(job.run)
        assert schema[job.node] == job.schema.__name__  # its options are a node of the config


def _metrics(directory: Path, data) -> None:
    directory.mkdir(parents=True)
    text = data if isinstance(data, str) else json.dumps(data)
    (directory / "metrics.json").write_text(text)


def test_the_sweep_callback_reports_each_kind_of_job_by_its_metrics(tmp_path, monkeypatch, capsys):
    calls = []
    monkeypatch.setattr(callback, "REPORTERS", {"predict": calls.append})
    _metrics(tmp_path / "0-predict-none", {"job": "predict"})
    _metrics(tmp_path / "1-predict-early", {"job": "predict"})
    _metrics(tmp_path / "2-episodes-x", {"job": "episodes"})
    _metrics(tmp_path / "3-broken", "{not json")
    assert callback.report_sweep(tmp_path) == ["predict"]
    assert calls == [tmp_path]  # once for the sweep; episodes has no reporter
    assert "report   skipped" in capsys.readouterr().out
    calls.clear()
    assert callback.report_sweep(tmp_path / "2-episodes-x") == [] and calls == []


# -- recipes ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Inner:
    size: int = 3
    verbose: bool = dataclasses.field(default=False, metadata={"artifact": False})


@dataclasses.dataclass(frozen=True)
class _Outer:
    inner: _Inner = dataclasses.field(default_factory=_Inner)
    sizes: tuple[int, ...] = (1, 2)
    workers: int = dataclasses.field(default=1, metadata={"artifact": False})


def test_artifact_config_drops_the_marked_fields_at_any_depth():
    assert artifact_config(_Outer()) == {"inner": {"size": 3}, "sizes": [1, 2]}
    assert artifact_config(_Outer(workers=8, inner=_Inner(verbose=True))) == artifact_config(
        _Outer()
    )


def _predictor_key(train: TrainConfig, window: WindowConfig | None = None) -> str:
    window = window or WindowConfig()
    recipe = predictor_recipe(
        "dataset-x", Path("unused"), PredictorConfig.smoke(), "none", window, train, seed=0
    )
    return recipe.key


def test_recipe_keys_ignore_how_an_artifact_is_built_and_follow_what_it_is(smoke):
    dataset = smoke.dataset
    key = dataset_recipe(dataset, workers=1).key
    assert key.startswith("dataset-") and key == dataset_recipe(dataset, workers=6).key
    assert key == dataset_recipe(dataclasses.replace(dataset), workers=1).key
    for what in ({"steps": 61}, {"seed": 1}, {"env": dataclasses.replace(dataset.env, dt=0.2)}):
        assert dataset_recipe(dataclasses.replace(dataset, **what), 1).key != key, what

    train = TrainConfig()
    same = _predictor_key(train)
    assert same.startswith("predictor-none-") and same == _predictor_key(TrainConfig())
    for how in (
        {"logger": "none"},
        {"progress": False},
        {"num_workers": 4},
        {"accelerator": "cpu"},
        {"devices": 2},
    ):
        assert _predictor_key(dataclasses.replace(train, **how)) == same, how
    assert _predictor_key(train, WindowConfig(cache_episodes=2)) == same
    for what in ({"lr": 0.1}, {"max_steps": 10}, {"batch_size": 4}, {"max_delay": 0}):
        assert _predictor_key(dataclasses.replace(train, **what)) != same, what
    assert _predictor_key(train, WindowConfig(size=32)) != same
