"""The main job for now: simulate episodes, render the first, print events and statistics."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coopuq.baselines.navmesh import NavMeshPolicy
from coopuq.metrics import robot_outcomes, summarize
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.episode import EpisodeRecord, run_episode
from coopuq.sim.scenarios import EnvConfig


@dataclass(frozen=True)
class ScaleConfig:
    name: str = "demo"
    episodes: int = 20
    max_steps: int = 400
    render_size: int = 480


@dataclass(frozen=True)
class RenderConfig:
    enabled: bool = True
    format: str = "gif"
    episodes: int = 1


@dataclass(frozen=True)
class EpisodesJob:
    env: EnvConfig
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    seed: int = 0
    policy: str = "navmesh"
    out_dir: Path = Path("runs/episodes")


POLICIES = {"navmesh": NavMeshPolicy}


def _describe(ep: EpisodeRecord, index: int) -> str:
    lines = [f"episode {index}: events"]
    lines += [f"  t={t:5.1f} s  {agent:8s} {event}" for t, agent, event in ep.log]
    for r in robot_outcomes(ep):
        lines.append(
            f"  {r['agent']:8s} {r['event']:18s} time {r['time']:5.1f} s  "
            f"path {r['path_length']:5.2f} m  return {ep.returns[r['agent']]:7.2f}"
        )
    return "\n".join(lines)


def _format_summary(stats: dict) -> str:
    keys = ["SR", "CR_obs", "CR_npc", "CR_robot", "TR", "NT", "PL", "AA"]
    head = " | ".join(f"{k:>8s}" for k in keys)
    row = " | ".join(f"{stats[k]:8.3f}" for k in keys)
    return f"{stats['episodes']} episodes, {stats['robots']} robots\n{head}\n{row}"


def run(job: EpisodesJob) -> dict:
    """Run the job; writes episode_000.<format>, metrics.json into `job.out_dir`."""
    if job.policy not in POLICIES:
        raise ValueError(f"unknown policy {job.policy!r}; available: {sorted(POLICIES)}")
    if job.render.format not in ("gif", "mp4"):
        raise ValueError(f"render.format must be gif or mp4, got {job.render.format!r}")
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    env = CoopNavEnv(job.env)
    policy = POLICIES[job.policy](rng=np.random.default_rng(job.seed))
    episodes, rendered = [], []
    for k in tqdm(range(job.scale.episodes), desc=f"{job.env.scenario} episodes", unit="ep"):
        record = job.render.enabled and k < job.render.episodes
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
    tmp = out / "metrics.json.tmp"
    tmp.write_text(json.dumps(metrics, indent=2))
    tmp.replace(out / "metrics.json")
    for p in rendered:
        print(f"rendered {p}")
    print(f"metrics  {out / 'metrics.json'}")
    return metrics
