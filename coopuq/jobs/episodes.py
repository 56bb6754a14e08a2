"""job=episodes: simulate episodes of the `scenario` world with a policy, render the first,
print every robot's events and the navigation statistics."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from coopuq import checks, limits
from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.baselines.orca import OrcaPolicy
from coopuq.io import write_json_atomic
from coopuq.jobs import live_view
from coopuq.metrics import robot_outcomes, summarize
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.episode import EpisodeRecord, run_episode

if TYPE_CHECKING:
    from coopuq.jobs.config import RunConfig

# orca: privileged (the pedestrians' true states), not in the paper: coopuq/baselines/orca.py
POLICIES = {"navmesh": NavMeshPolicy, "orca": OrcaPolicy}
FORMATS = ("gif", "mp4")
MIN_RENDER_SIZE = 32  # the renderer's smallest image


@dataclass(frozen=True)
class RenderConfig:
    enabled: bool = True
    format: str = "gif"  # gif, or mp4 with `pip install coopuq[video]`
    episodes: int = 1  # how many of the first episodes to render
    size: int = 480  # px, the side of the image

    def __post_init__(self):
        checks.flag("episodes.render.enabled", self.enabled)
        checks.choice("episodes.render.format", self.format, FORMATS)
        checks.integer("episodes.render.episodes", self.episodes, 0, limits.EPISODES)
        checks.integer("episodes.render.size", self.size, MIN_RENDER_SIZE, limits.RENDER_SIZE)

    @property
    def active(self) -> bool:
        return self.enabled and self.episodes > 0


@dataclass(frozen=True)
class EpisodesConfig:
    """job=episodes' own options (node `episodes`); the world is the `scenario` node, whose
    `max_steps` is the episode length."""

    count: int = 20  # episodes, with seeds seed, seed + 1, ...
    policy: str = "navmesh"  # shortest paths on the static map; or orca (privileged)
    render: RenderConfig = field(default_factory=RenderConfig)

    def __post_init__(self):
        checks.integer("episodes.count", self.count, minimum=1, maximum=limits.EPISODES)
        if self.policy not in POLICIES:
            raise ValueError(
                f"episodes.policy: unknown policy {self.policy!r}; available: {sorted(POLICIES)}"
            )


def check_video_backend() -> None:
    """MP4 needs the ffmpeg that the `video` extra installs; refuse before anything runs."""
    from coopuq.sim.render import has_mp4_backend  # PIL and the drawing code, only here

    if not has_mp4_backend():
        raise ValueError(
            "episodes.render.format=mp4 needs ffmpeg: pip install coopuq[video] "
            "(or episodes.render.format=gif, or episodes.render.enabled=false)"
        )


def _describe(ep: EpisodeRecord, index: int) -> str:
    lines = [f"episode {index}: events"]
    lines += [f"  t={t:5.1f} s  {agent:8s} {event}" for t, agent, event in ep.log]
    for r in robot_outcomes(ep):
        lines.append(
            f"  {r['agent']:8s} {r['event']:18s} time {r['time']:5.1f} s  "
            f"path {r['path_length']:5.2f} m  return {ep.returns[r['agent']]:7.2f}"
        )
    return "\n".join(lines)


SUMMARY_LEGEND = (
    "SR success, CR_obs / CR_npc / CR_robot collision with obstacles / pedestrians / robots, "
    "TR timeout (rates over robots); NT navigation time (s) and PL path length (m) over robots "
    "that reached their goal; AA mean acceleration (m/s^2); AA_authors the authors' "
    "per-episode sum of |change in speed| (m/s)"
)


def _format_summary(stats: dict) -> str:
    keys = ["SR", "CR_obs", "CR_npc", "CR_robot", "TR", "NT", "PL", "AA", "AA_authors"]
    width = {k: max(8, len(k)) for k in keys}
    head = " | ".join(f"{k:>{width[k]}s}" for k in keys)
    row = " | ".join(f"{stats[k]:{width[k]}.3f}" for k in keys)
    counts = f"{stats['episodes']} episodes, {stats['robots']} robots"
    return f"{counts}\n{head}\n{row}\n{SUMMARY_LEGEND}"


def run(cfg: RunConfig) -> dict:
    """Run the job; writes episode_000.<format>, metrics.json into `cfg.out_dir`."""
    options, render, env_cfg = cfg.episodes, cfg.episodes.render, cfg.scenario
    if render.active and render.format == "mp4":
        check_video_backend()
    env = CoopNavEnv(env_cfg)
    policy = POLICIES[options.policy](rng=np.random.default_rng(cfg.seed))
    act, reset, view = live_view.watch(cfg, env, policy)  # the viewer's errors: nothing written
    episodes, rendered = [], []
    try:
        out = Path(cfg.out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for k in tqdm(range(options.count), desc=f"{env_cfg.scenario} episodes", unit="ep"):
            record = render.active and k < render.episodes
            ep = run_episode(env, act, seed=cfg.seed + k, record_states=record, reset_policy=reset)
            episodes.append(ep)
            if record:
                rendered.append(_render(ep, out, k, render, env_cfg))
    finally:
        if view is not None:
            view.close()
    return _report_episodes(cfg, episodes, rendered, out)


def _render(ep: EpisodeRecord, out: Path, k: int, render: RenderConfig, env_cfg) -> str:
    from coopuq.sim.render import save_episode

    path = save_episode(
        ep.states,
        out / f"episode_{k:03d}.{render.format}",
        fps=int(round(1 / env_cfg.dt)),
        size_px=render.size,
    )
    ep.states.clear()
    return str(path)


def _report_episodes(cfg: RunConfig, episodes: list, rendered: list[str], out: Path) -> dict:
    """Print the first episode's events and the statistics; write and return the metrics."""
    env_cfg, options = cfg.scenario, cfg.episodes
    print(_describe(episodes[0], 0))
    stats = summarize(episodes)
    print(_format_summary(stats))
    metrics = {
        "job": "episodes",
        "scenario": env_cfg.scenario,
        "policy": options.policy,
        "seed": cfg.seed,
        "scale": cfg.scale,
        "max_steps": env_cfg.max_steps,
        **stats,
        "rendered": rendered,
        "per_robot": [robot_outcomes(ep) for ep in episodes],
    }
    write_json_atomic(out / "metrics.json", checks.json_ready(metrics), owner="episodes")
    for p in rendered:
        print(f"rendered {p}")
    print(f"metrics  {out / 'metrics.json'}")
    return metrics
