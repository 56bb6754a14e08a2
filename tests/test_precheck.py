"""The command line checked before the heavy imports (coopuq.jobs.precheck, option_index).

The reference for every refusal is the full composition against the typed schema
(coopuq.jobs.config.compose): the quick check may only refuse what it refuses too, and must
let through every command the README gives.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from coopuq.jobs import option_index
from coopuq.jobs.config import compose
from coopuq.jobs.precheck import _lookup, check

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def index():
    return option_index.build()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train.lrr=0.1"], "unknown option train.lrr; did you mean train.lr? train takes: "),
        (["fusoin=early"], "unknown option fusoin; did you mean fusion? options are: algo,"),
        (["lr=0.1"], "unknown option lr; did you mean algo.lr or train.lr? options are:"),
        (["+train.bogus=1"], "unknown option train.bogus; train takes: accelerator, batch_size"),
        (["scale=smok"], "Could not find 'scale/smok'; did you mean smoke? choose one of: cpu,"),
        (["scenario@dataset.env=trian"], "Could not find 'scenario/trian'; did you mean train?"),
        (["job=polcy"], "unknown job 'polcy'; did you mean policy? known jobs: paper, predict"),
        (["train.lr=abc"], "train.lr must be a float, got 'abc'"),
        (["train.max_steps=2.5"], "train.max_steps must be an integer, got 2.5"),
        (["eval.oracle=maybe"], "eval.oracle must be a boolean, got 'maybe'"),
        (["-m", "rl.seed=0,1,x"], "rl.seed must be an integer, got 'x'"),
    ],
)
def test_what_the_schema_refuses_is_refused_quickly_with_the_nearest_key(index, argv, message):
    with pytest.raises(ValueError) as quick:
        check(argv, index)
    assert str(quick.value).startswith(message)
    assert "\n" not in str(quick.value)
    single = [a for a in argv if a != "-m"]
    single = [s.replace("0,1,x", "x") for s in single]  # compose takes one value per key
    with pytest.raises(ValueError):  # the reference: the full typed composition
        compose([*single, "out_dir=x"])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train.lr"], "'train.lr' is not an override: write train.lr=VALUE"),
        (["-m", "fusion=early,"], "'fusion=early,' ends with a comma: a sweep lists its values"),
        (["-m", "fusion=early,,late"], "'fusion=early,,late' has two commas in a row"),
        (["x=[1,2"], "cannot parse override 'x=[1,2' (no viable alternative at input '[1,2')"),
        (["fusion=early,late"], "fusion=early,late sweeps over several values: add -m"),
        (["--mulitrun"], "unknown flag --mulitrun; did you mean --multirun?"),
    ],
)
def test_grammar_errors_are_one_line_of_ours(index, argv, message):
    with pytest.raises(ValueError) as err:
        check(argv, index)
    assert str(err.value).startswith(message)
    assert "\n" not in str(err.value) and "hydra.cc" not in str(err.value)


README_COMMANDS = [
    "-m fusion=early,late,none scale=smoke",
    "-m job=predict fusion=early,late,none",
    "experiment=table1 scale=cpu",
    "job=predict fusion=early fusion.aggregates=[uncertainty]",
    "job=policy scale=smoke policy=coopuq fusion=early predictor.decoder=direct",
    "job=navigate policy=navmesh navigate.scenarios=[dense_crowd] navigate.episodes=300",
    "-m job=policy policy=coopuq fusion=early rl.seed=0,1,2",
    "experiment=table2 hydra/launcher=joblib",
    "job=predict scale=smoke train.max_steps=10 train.lr=0.1 train.max_steps='12'",
    "scenario@dataset.env=train dataset/size=demo eval.oracle=yes ~experiment",
    "hydra.run.dir=/tmp/x train.accelerator=gpu train.devices=4 --cfg job",
    "--help",
]


@pytest.mark.parametrize("command", README_COMMANDS)
def test_valid_command_lines_pass(index, command):
    check(command.split(), index)


def test_the_index_knows_every_key_of_the_composed_config(index):
    """Every key of the default composed config (YAML files and schema) is in the index."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    from coopuq.jobs.config import register
    from coopuq.paths import config_dir

    register()
    with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
        cfg = hydra_compose(config_name="config", overrides=["out_dir=x"])
    keys = []

    def walk(node, path):
        for key, value in node.items():
            keys.append(path + key)
            if isinstance(value, dict):
                walk(value, path + key + ".")

    walk(OmegaConf.to_container(cfg, resolve=False), "")
    assert len(keys) > 200
    missing = [key for key in keys if _lookup(index["options"], key)[0] is None]
    assert missing == []


def test_the_cache_is_used_only_when_built_from_this_source(index, tmp_path):
    path = tmp_path / "coopuq" / "options.json"
    option_index.store(index, path, stamp="abc")
    assert option_index.cached(path, stamp="abc") == index
    assert option_index.cached(path, stamp="other source") is None
    path.write_text("{not json")
    assert option_index.cached(path, stamp="abc") is None
    path.write_text(json.dumps({"format": 1, "fingerprint": "abc", "index": {"jobs": 3}}))
    assert option_index.cached(path, stamp="abc") is None
    blocked = tmp_path / "file"
    blocked.write_text("")
    option_index.store(index, blocked / "options.json", stamp="abc")  # unwritable: skipped
    assert blocked.read_text() == ""


def test_the_fingerprint_follows_the_source(tmp_path, monkeypatch):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "a.py").write_text("x: int = 1\n")
    monkeypatch.setattr(option_index, "PACKAGE", package)
    before = option_index.fingerprint()
    assert option_index.fingerprint() == before
    (package / "a.py").write_text("x: int = 2\n")
    assert option_index.fingerprint() != before


def test_a_mistyped_key_is_refused_without_importing_torch(index, tmp_path):
    option_index.store(index, tmp_path / "coopuq" / "options.json")
    code = (
        "import sys; sys.argv = ['coopuq', 'train.lrr=1']\n"
        "from coopuq.run import main\n"
        "try:\n    main()\nexcept SystemExit as e:\n"
        "    print(e.code, 'torch' in sys.modules, 'lightning' in sys.modules)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"XDG_CACHE_HOME": str(tmp_path), "PYTHONPATH": str(ROOT), "PATH": "/usr/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.stdout.split() == ["2", "False", "False"], r.stderr
    assert r.stderr.strip() == (
        "coopuq: error: unknown option train.lrr; did you mean train.lr? train takes: "
        "accelerator, batch_size, devices, labels, logger, lr, max_delay, max_steps, "
        "max_time_s, num_workers, progress, val_every, val_windows"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["coopuq"]  # no run directory
