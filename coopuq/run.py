"""`python -m coopuq.run`: the Hydra entry point. Hydra stays here; the jobs take typed objects."""

from __future__ import annotations

import dataclasses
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
        seed=int(data["seed"]),
        policy=str(data["policy"]),
        out_dir=Path(data["out_dir"]),
    )


def build_predict_job(data: dict):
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
    return PredictJob(
        dataset=dataset_config_from(scale, data["data"], data["seed"]),
        predictor=predictor,
        fusion=data["fusion"]["mode"],
        aggregates=tuple(data["fusion"].get("aggregates") or ()),
        train=train,
        eval=evaluation,
        seed=int(data["seed"]),
        dataset_workers=int(data["data"]["workers"]),
        threads=int(data["threads"]),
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


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict | None:
    try:
        return run_job(cfg)
    except (ValueError, FileNotFoundError) as err:
        print(f"coopuq: error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
