"""`python -m coopuq.run`: the Hydra entry point. Hydra stays here; the jobs take typed objects.

A bad value is one line on stderr and exit status 2; Ctrl-C is one line and status 130.
"""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from coopuq.paths import config_dir
from coopuq.sim.scenarios import EnvConfig


def _typed(cls, data: dict, what: str):
    """Build a dataclass from a config section; unknown keys are a one-line error."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"unknown {what} option(s) {unknown}; valid: {sorted(names)}")
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


def build_episodes_job(data: dict):
    from coopuq.jobs.episodes import EpisodesJob, RenderConfig, ScaleConfig

    scale = ScaleConfig(
        **{k: data["scale"][k] for k in ("name", "episodes", "max_steps", "render_size")}
    )
    env = EnvConfig.from_dict({**data["scenario"], "max_steps": scale.max_steps})
    return EpisodesJob(
        env=env,
        scale=scale,
        render=_typed(RenderConfig, data["render"], "render"),
        seed=data["seed"],
        policy=str(data["policy"]),
        out_dir=Path(data["out_dir"]),
    )


def build_predict_job(data: dict):
    from coopuq import checks
    from coopuq.data.cli import dataset_config_from
    from coopuq.jobs.predict import PredictJob
    from coopuq.lit.evaluate import EvalConfig
    from coopuq.lit.train import TrainConfig
    from coopuq.models.sogmp import PredictorConfig

    scale = data["scale"]
    preset = scale.get("predictor", "demo")
    if preset not in ("smoke", "demo", "paper"):
        raise ValueError(f"scale.predictor must be smoke, demo or paper, got {preset!r}")
    past, future = data["data"]["window"]["past"], data["data"]["window"]["future"]
    predictor = getattr(PredictorConfig, preset)(past=past, future=future)
    train = _typed(TrainConfig, {**scale.get("train", {}), **data["train"]}, "train")
    evaluation = _typed(EvalConfig, {**scale.get("eval", {}), **data["eval"]}, "eval")
    checks.integer("seed", data["seed"], minimum=0)
    return PredictJob(
        dataset=dataset_config_from(scale, data["data"], data["seed"]),
        predictor=predictor,
        fusion=data["fusion"]["mode"],
        aggregates=tuple(data["fusion"].get("aggregates") or ()),
        train=train,
        eval=evaluation,
        seed=data["seed"],
        dataset_workers=data["data"]["workers"],
        threads=data["threads"],
        cache_dir=Path(data["cache_dir"]),
        out_dir=Path(data["out_dir"]),
    )


def run_job(cfg: DictConfig):
    data = OmegaConf.to_container(cfg, resolve=True)
    if data["job"] == "episodes":
        from coopuq.jobs.episodes import run

        return run(build_episodes_job(data))
    if data["job"] == "predict":
        from coopuq.jobs.predict import run

        return run(build_predict_job(data))
    raise ValueError(f"job must be predict or episodes, got {data['job']!r}")


def _interrupted() -> None:
    print("coopuq: interrupted", file=sys.stderr)
    sys.exit(130)


GROUP_CHOICE = re.compile(r"[A-Za-z0-9_-]+")


def check_group_choices(choices: dict) -> None:
    """Config group choices are plain names: `scenario=../../x` would load a YAML file from
    anywhere, since Hydra resolves a choice as a path under the config directory."""
    for group, choice in choices.items():
        if choice is not None and not GROUP_CHOICE.fullmatch(str(choice)):
            known = sorted(p.stem for p in (config_dir() / group).glob("*.yaml"))
            hint = f"; choose one of {known}" if known else ""
            raise ValueError(f"{group}={choice!r} is not a config name{hint}")


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> dict | None:
    from hydra.core.hydra_config import HydraConfig

    try:
        check_group_choices(dict(HydraConfig.get().runtime.choices))
        return run_job(cfg)
    except (ValueError, OSError) as err:  # FileNotFoundError, PermissionError, ... name paths
        print(f"coopuq: error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        _interrupted()


def main() -> dict | None:
    """The console script: Ctrl-C while Hydra composes the config is one line too."""
    try:
        return _hydra_main()
    except KeyboardInterrupt:
        _interrupted()


if __name__ == "__main__":
    main()
