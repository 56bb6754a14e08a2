"""The main job for now: simulate episodes, render the first, print events and statistics."""

from __future__ import annotations

import importlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coopuq import checks
from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.io import write_json_atomic
from coopuq.metrics import robot_outcomes, summarize
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.episode import EpisodeRecord, run_episode
from coopuq.sim.scenarios import EnvConfig

POLICIES = {"navmesh": NavMeshPolicy}
FORMATS = ("gif", "mp4")
MIN_RENDER_SIZE = 32  # the renderer's smallest image


@dataclass(frozen=True)
class ScaleConfig:
    name: str = "demo"
    episodes: int = 20
    max_steps: int = 400
    render_size: int = 480

    def __post_init__(self):
        checks.integer("scale.episodes", self.episodes, minimum=1)
        checks.integer("scale.max_steps", self.max_steps, minimum=1)
        checks.integer("scale.render_size", self.render_size, minimum=MIN_RENDER_SIZE)


@dataclass(frozen=True)
class RenderConfig:
    enabled: bool = True
    format: str = "gif"
    episodes: int = 1

    def __post_init__(self):
        checks.flag("render.enabled", self.enabled)
        checks.choice("render.format", self.format, FORMATS)
        checks.integer("render.episodes", self.episodes, minimum=0)


@dataclass(frozen=True)
class EpisodesJob:
    env: EnvConfig
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    seed: int = 0
    policy: str = "navmesh"
    out_dir: Path = Path("runs/episodes")

    def __post_init__(self):
        if self.policy not in POLICIES:
            raise ValueError(f"unknown policy {self.policy!r}; available: {sorted(POLICIES)}")
        checks.integer("seed", self.seed, minimum=0)

    @property
    def renders(self) -> bool:
        return self.render.enabled and self.render.episodes > 0


def check_video_backend() -> None:
    """MP4 needs the ffmpeg that the `video` extra installs; refuse before anything runs."""
    try:
        ffmpeg = importlib.import_module("imageio_ffmpeg")
        ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError):
        raise ValueError(
            "render.format=mp4 needs ffmpeg: pip install coopuq[video] "
            "(or render.format=gif, or render.enabled=false)"
        ) from None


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


def run(job: EpisodesJob) -> dict:
    """Run the job; writes episode_000.<format>, metrics.json into `job.out_dir`."""
    if job.renders and job.render.format == "mp4":
        check_video_backend()
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = CoopNavEnv(job.env)
    policy = POLICIES[job.policy](rng=np.random.default_rng(job.seed))
    episodes, rendered = [], []
    for k in tqdm(range(job.scale.episodes), desc=f"{job.env.scenario} episodes", unit="ep"):
        record = job.renders and k < job.render.episodes
        ep = run_episode(
            env, policy, seed=job.seed + k, record_states=record, reset_policy=policy.reset
        )
        episodes.append(ep)
        if record:
            from coopuq.sim.render import save_episode

            path = save_episode(
                ep.states,
                out / f"episode_{k:03d}.{job.render.format}",
                fps=int(round(1 / job.env.dt)),
                size_px=job.scale.render_size,
            )
            rendered.append(str(path))
            ep.states.clear()
    print(_describe(episodes[0], 0))
    stats = summarize(episodes)
    print(_format_summary(stats))
    metrics = {
        "job": "episodes",
        "scenario": job.env.scenario,
        "policy": job.policy,
        "seed": job.seed,
        "scale": asdict(job.scale),
        **stats,
        "rendered": rendered,
        "per_robot": [robot_outcomes(ep) for ep in episodes],
    }
    write_json_atomic(out / "metrics.json", checks.json_ready(metrics), owner="episodes")
    for p in rendered:
        print(f"rendered {p}")
    print(f"metrics  {out / 'metrics.json'}")
    return metrics
