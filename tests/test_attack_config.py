"""Issue 19 §5, the config cases: every name that becomes a path is a plain name, every size
has an upper bound (coopuq.limits), every number is finite, all checked before anything runs.

Most cases build the config dataclasses directly (microseconds each); a few go through the
composed command line, to show the option is named as the user wrote it and nothing is
written (cache, run directory).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from coopuq import checks, limits
from coopuq.data.build import DatasetConfig, DatasetConfigError
from coopuq.jobs.config import compose
from coopuq.jobs.episodes import EpisodesConfig, RenderConfig
from coopuq.jobs.navigate import NavigateConfig
from coopuq.lit.train import TrainConfig
from coopuq.models.policy import PolicyNetConfig
from coopuq.models.sogmp import PredictorConfig
from coopuq.rl.config import PolicyConfig, RLConfig
from coopuq.sim.reward import RewardConfig
from coopuq.sim.robots import RobotConfig
from coopuq.sim.scenarios import EnvConfig, ScenarioError, load_scenario, sample_scene
from tests.test_jobs_errors import main as _main  # noqa: E402  (python -m coopuq.run in-process)

HUGE = 10**20


@pytest.fixture
def keep_threads():
    import torch

    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


@pytest.mark.parametrize(
    "overrides, needle",
    [
        (["job=policy", "policy.method=../../../x"], "policy.method must be a plain name"),
        *[
            pytest.param(*case, marks=pytest.mark.slow)  # about a second each: Hydra starts
            for case in [
                (["job=policy", "policy.method=/tmp/abs"], "policy.method must be a plain name"),
                (["job=policy", "rl.eval_scenario=../../x"], "rl.eval_scenario must be a plain"),
                (["job=policy", "rl.eval_scenario=nosuch"], "unknown scenario 'nosuch'"),
                (["job=episodes", "scenario.reward.goal=nan"], "scenario.reward.goal must be"),
                (["job=episodes", "scenario.robot.max_speed=1e308"], "scenario.robot.max_speed"),
                (["job=policy", f"rl.workers={HUGE}"], "rl.workers must be at most 32"),
                (["job=navigate", f"navigate.num_envs={HUGE}"], "navigate.num_envs must be at"),
                ([f"seed={HUGE}"], "seed must be at most 2,147,483,647"),
            ]
        ],
    ],
)
def test_bad_options_are_refused_on_the_command_line_before_anything_runs(
    monkeypatch, capsys, tmp_path, keep_threads, overrides, needle
):
    code, err = _main(monkeypatch, capsys, tmp_path, *overrides)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("coopuq: error: ") and needle in lines[0], err
    assert not (tmp_path / "cache").exists()
    assert not list((tmp_path / "run").glob("*.json"))
    assert not list(tmp_path.parent.glob("x")) and not Path("/tmp/abs").exists()


def test_an_empty_cache_dir_is_refused(monkeypatch, capsys, tmp_path, keep_threads):
    monkeypatch.chdir(tmp_path)
    code, err = _main(monkeypatch, capsys, tmp_path, "job=predict", "cache_dir=")
    assert code == 2 and "cache_dir must name a directory" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # Hydra's own run directory
    assert not list((tmp_path / "run").glob("*.json"))


PLAIN_NAME = "must be a plain name"
AT_MOST = "must be at most"


@pytest.mark.parametrize(
    "build, needle",
    [
        # names that become paths
        (lambda: PolicyConfig(method=""), PLAIN_NAME),
        (lambda: PolicyConfig(method=".."), PLAIN_NAME),
        (lambda: PolicyConfig(method="a/b"), PLAIN_NAME),
        (lambda: RLConfig(scenario="/etc/x"), PLAIN_NAME),
        (lambda: RLConfig(eval_scenario="../../x"), PLAIN_NAME),
        # silently wrong
        (lambda: RewardConfig(goal=float("nan")), "reward.goal must be a finite number"),
        (lambda: RewardConfig(progress_scale=1e308), "reward.progress_scale must be a finite"),
        (lambda: RobotConfig(max_speed=1e308), "robot.max_speed must be at most 100"),
        (lambda: PredictorConfig(res_layers=-1), "predictor.res_layers must be a non-negative"),
        (lambda: PredictorConfig(kl_weight=float("nan")), "predictor.kl_weight must be a finite"),
        (lambda: RLConfig(workers=HUGE), "rl.workers " + AT_MOST),
        (lambda: NavigateConfig(num_envs=HUGE), "navigate.num_envs " + AT_MOST),
        # unbounded sizes
        (lambda: EnvConfig(num_beams=10**7), "num_beams " + AT_MOST),
        (lambda: EnvConfig(num_beams=10**9), "num_beams " + AT_MOST),
        (lambda: EnvConfig(num_robots=10**4), "num_robots " + AT_MOST),
        (lambda: EnvConfig(num_pedestrians=(5, 10**3)), "num_pedestrians " + AT_MOST),
        (lambda: EnvConfig(num_pedestrians=(5, 10**5)), "num_pedestrians " + AT_MOST),
        (lambda: DatasetConfig(EnvConfig(), steps=10**9), "steps " + AT_MOST),
        (
            lambda: DatasetConfig(EnvConfig(), episodes={"train": 10**9}),
            "episodes.train " + AT_MOST,
        ),
        (lambda: EpisodesConfig(count=10**9), "episodes.count " + AT_MOST),
        (lambda: RenderConfig(size=10**5), "episodes.render.size " + AT_MOST),
        (lambda: PolicyNetConfig(conv_kernel=1000), "net.conv_kernel " + AT_MOST),
        (lambda: TrainConfig(num_workers=200), "train.num_workers " + AT_MOST),
        (lambda: RLConfig(num_envs=1000, rollout=1000), "rl.num_envs × rl.rollout must be"),
        # tracebacks for user errors (huge integers, negative kernels, huge floats)
        (lambda: PolicyNetConfig(gru_hidden=HUGE), "net.gru_hidden " + AT_MOST),
        (lambda: PredictorConfig(hidden=HUGE), "predictor.hidden " + AT_MOST),
        (lambda: RLConfig(rollout=HUGE), "rl.rollout " + AT_MOST),
        (lambda: RLConfig(seed=HUGE), "rl.seed " + AT_MOST),
        (lambda: PolicyNetConfig(conv_kernel=-3), "net.conv_kernel must be an integer >= 2"),
        (lambda: PredictorConfig(kernel=-3), "predictor.kernel must be a positive integer"),
        (lambda: PolicyNetConfig(init_log_std=1e308), "net.init_log_std must be a finite number"),
        (lambda: PredictorConfig(hidden=10**400), "predictor.hidden " + AT_MOST),
    ],
)
def test_config_dataclasses_refuse_paths_and_unbounded_values(build, needle):
    with pytest.raises((ValueError, DatasetConfigError)) as info:
        build()
    message = str(info.value)
    assert needle in message and "\n" not in message and len(message) < 300


def test_the_bounds_hold_the_paper_preset():
    """The paper's own sizes stay inside every bound (they are what the bounds guard)."""
    assert EnvConfig(num_beams=720, num_robots=3, num_pedestrians=(12, 15)).num_beams == 720
    assert RLConfig(num_envs=10, rollout=1000).iterations >= 1
    assert PolicyNetConfig.paper().gru_hidden <= limits.WIDTH
    assert PredictorConfig.paper().res_layers <= limits.LAYERS
    assert RenderConfig(size=640).size == 640
    assert NavigateConfig(episodes=1000, num_envs=10).episodes == 1000


@pytest.mark.parametrize(
    "overrides, needle",
    [
        ({"robot_spacing": 100.0}, "cannot place 3 robots (num_robots, robot_spacing"),
        ({"num_robots": 32, "robot_spacing": 3.0}, "cannot place 32 robots"),
        (
            {"robot_goal_distance": (100.0, 200.0), "robot_routes": "random"},
            "cannot place a robot goal robot_goal_distance=[100.0, 200.0] m from its start",
        ),
    ],
)
def test_robots_that_cannot_be_placed_are_one_line_naming_the_options(overrides, needle):
    cfg = load_scenario("train", **overrides)
    with pytest.raises(ScenarioError) as info:
        sample_scene(cfg, np.random.default_rng(0))
    assert needle in str(info.value) and "\n" not in str(info.value)


def _options(config, prefix: str = ""):
    """(dotted name, value) of every leaf option of the frozen config dataclass `config`."""
    for f in dataclasses.fields(config):
        value, name = getattr(config, f.name), prefix + f.name
        if dataclasses.is_dataclass(value):
            yield from _options(value, name + ".")
        else:
            yield name, value


def _with(config, dotted: list[str], value):
    """`config` with the option at `dotted` set to `value` (every level's checks run again)."""
    head, *rest = dotted
    inner = value if not rest else _with(getattr(config, head), rest, value)
    return dataclasses.replace(config, **{head: inner})


# an angle's noise wraps; a radius of inf means "everyone hears everyone" (documented)
UNBOUNDED_ON_PURPOSE = {"heading_noise", "comm_radius"}


def _attacks(value) -> list:
    if isinstance(value, bool) or value is None:
        return []
    if isinstance(value, int):
        return [10**20, -(10**20), 10**400]
    if isinstance(value, float):
        return [float("nan"), 1e308, -1e308]
    if isinstance(value, tuple) and value and all(checks.real_number(v) is not None for v in value):
        return [tuple(10**20 if isinstance(v, int) else 1e308 for v in value)]
    return []


def test_every_number_a_user_sets_is_bounded_and_finite():
    """Each integer or float option of the composed config (the smoke scale), set to 10**20,
    10**400, NaN or ±1e308, is refused in one line naming it: the sweep that found
    window.size, algo.epochs, train.devices, dataset.collect.noise=nan, cost.safety_radius and
    scenario.generated_size (which hung) unbounded."""
    cfg = compose(["scale=smoke", "out_dir=unused"])
    tried = 0
    for name, value in _options(cfg):
        if name.rsplit(".", 1)[-1] in UNBOUNDED_ON_PURPOSE:
            continue
        for attack in _attacks(value):
            tried += 1
            with pytest.raises((ValueError, DatasetConfigError)) as info:
                _with(cfg, name.split("."), attack)
            message = str(info.value)
            assert name.rsplit(".", 1)[-1] in message, (name, attack, message)
            assert "\n" not in message and len(message) < 300, (name, message)
    assert tried > 250
