"""`python -m coopuq.run`: the Hydra entry point. Hydra stays here; the jobs take typed objects."""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from coopuq.jobs.episodes import EpisodesJob, RenderConfig, ScaleConfig
from coopuq.jobs.episodes import run as run_episodes
from coopuq.paths import config_dir
from coopuq.sim.scenarios import EnvConfig


def build_job(cfg: DictConfig) -> EpisodesJob:
    """Typed job from the composed config (raises ValueError on bad values)."""
    data = OmegaConf.to_container(cfg, resolve=True)
    try:
        scale = ScaleConfig(**data["scale"])
        render = RenderConfig(**data["render"])
    except TypeError as err:  # an unknown or missing key in a config group
        raise ValueError(f"bad scale/render config: {err}") from err
    env = EnvConfig.from_dict({**data["scenario"], "max_steps": scale.max_steps})
    return EpisodesJob(
        env=env,
        scale=scale,
        render=render,
        seed=int(data["seed"]),
        policy=str(data["policy"]),
        out_dir=Path(data["out_dir"]),
    )


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict | None:
    try:
        return run_episodes(build_job(cfg))
    except ValueError as err:
        print(f"coopuq: error: {err}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
