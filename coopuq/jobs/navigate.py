"""job=navigate: Table II's evaluation of one method (§V-B), in and out of distribution.

    coopuq job=navigate policy=coopuq fusion=early        # trains the policy first if needed
    coopuq job=navigate policy=navmesh                    # a baseline (also policy=orca)
    coopuq job=navigate policy=coopuq navigate.scenarios=[rushing] navigate.delay=2

Per scenario (`navigate.scenarios`: the test world and the three OOD worlds by default) it runs
`navigate.episodes` episodes, episode k reset with `evaluation_seed(navigate.seed, k)` for
every method, so all methods meet the same situations. A trained policy (the policy job's
cached artifact, trained or resumed here when missing; the training seed is `rl.seed`) acts
with its mean action in `navigate.num_envs` lockstep envs with one batched forward per step
(coopuq.rl.evaluate); a baseline (NavMesh; ORCA, privileged) runs the same episodes one by
one. Every robot's outcome and trajectory becomes Table II's metrics with their spread and
Wilson intervals (coopuq.metrics.navigation.table2_metrics), written to metrics.json
(the schema: docs/navigate_metrics.md) with every robot's outcome, and the trajectories to
trajectories_<scenario>.npz; a sweep's report merges the seeds into Table II.

`viewer=foxglove` streams the episodes to the Foxglove app as they run (coopuq.jobs.live_view;
one server per scenario): a baseline's one by one, a trained policy's in one env of the
batched loop (coopuq.rl.evaluate calls the viewer before each world step).
"""

from __future__ import annotations

import dataclasses
import io
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from tqdm import tqdm

from coopuq import checks, limits
from coopuq.io import write_json_atomic
from coopuq.jobs.live_view import watch
from coopuq.metrics.navigation import robot_outcomes, table2_metrics
from coopuq.metrics.social import PERSONAL_SPACE
from coopuq.rl.evaluate import evaluation_seed, policy_episodes, record_episode
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.episode import EpisodeRecord, run_episode
from coopuq.sim.events import GOAL
from coopuq.sim.scenarios import load_scenario, scenario_names

if TYPE_CHECKING:
    from coopuq.jobs.config import RunConfig

SCENARIOS = ("test", "unseen_layouts", "dense_crowd", "rushing")
PRIVILEGED = ("orca",)
SHOWN = ("SR", "CR_obs", "CR_npc", "CR_robot", "TR", "NT", "PL", "AA", "ITR", "SD")


@dataclass(frozen=True)
class NavigateConfig:
    """job=navigate's options (node `navigate`); the method is `policy`, its cooperation
    `fusion.mode`, its training seed `rl.seed`."""

    scenarios: tuple[str, ...] = SCENARIOS
    episodes: int = 100  # per scenario (the paper: 1,000 per seed)
    seed: int = 10_000  # evaluation episodes; keep it apart from the training seeds
    num_envs: int = 10  # lockstep envs of a learned policy's batched forward
    personal_space: float = PERSONAL_SPACE  # m of clearance: an intrusion (ITR, SD)
    delay: int | None = None  # message delay at evaluation, steps (None: as trained)
    max_steps: int | None = None  # episode length, steps (None: each scenario's own, 40 s)
    record: bool = True  # keep episode 0 of the first scenario for Fig. 5 (fig5_episode.*)
    workers: int = 0  # env worker processes of a learned policy's lockstep envs (0: in process)

    def __post_init__(self):
        checks.tuples_from_lists(self)
        if not isinstance(self.scenarios, tuple) or not self.scenarios:
            raise ValueError(f"navigate.scenarios must be a non-empty list, got {self.scenarios!r}")
        known = scenario_names()
        for name in self.scenarios:
            if name not in known:
                raise ValueError(f"navigate.scenarios: unknown scenario {name!r}; known: {known}")
        if len(set(self.scenarios)) != len(self.scenarios):
            raise ValueError(f"navigate.scenarios lists a scenario twice: {self.scenarios}")
        checks.integer("navigate.episodes", self.episodes, minimum=1, maximum=limits.EPISODES)
        checks.integer("navigate.seed", self.seed, minimum=0, maximum=limits.SEED)
        checks.integer("navigate.num_envs", self.num_envs, minimum=1, maximum=limits.ENVS)
        checks.number(
            "navigate.personal_space", self.personal_space, minimum=0.0, maximum=limits.LENGTH
        )
        if self.delay is not None:
            checks.integer("navigate.delay", self.delay, minimum=0, maximum=limits.EPISODE_STEPS)
        if self.max_steps is not None:
            checks.integer("navigate.max_steps", self.max_steps, 1, limits.EPISODE_STEPS)
        checks.flag("navigate.record", self.record)
        checks.integer("navigate.workers", self.workers, minimum=0, maximum=limits.PROCESSES)
        if self.workers > self.num_envs:
            raise ValueError(
                f"navigate.workers ({self.workers}) must not exceed navigate.num_envs "
                f"({self.num_envs})"
            )


def _baseline(method: str, seed: int):
    from coopuq.jobs.episodes import POLICIES

    return POLICIES[method](rng=np.random.default_rng(seed))


def baseline_episodes(
    method: str, env_cfg, options: NavigateConfig, on_episode, cfg: RunConfig | None = None
) -> list:
    """The baseline's episodes one by one; with `cfg.viewer=foxglove` streamed live."""
    env = CoopNavEnv(env_cfg)
    policy = _baseline(method, options.seed)
    act, reset, view = (policy, policy.reset, None) if cfg is None else watch(cfg, env, policy)
    out = []
    try:
        for k in range(options.episodes):
            seed = evaluation_seed(options.seed, k)
            out.append(run_episode(env, act, seed=seed, reset_policy=reset))
            on_episode(out[-1])
    finally:
        if view is not None:
            view.close()
    return out


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def write_recording(out: Path, states: list[dict], forecast, uncertainty, meta: dict) -> None:
    """Fig. 5's frames of one episode as plain data: fig5_episode.json (the world snapshots
    without their LiDAR, and `meta`) and, with maps, fig5_maps.npz (forecast, uncertainty)."""
    from coopuq.io import write_bytes_atomic, write_text_atomic

    snapshots = [{k: _plain(v) for k, v in st.items() if k != "lidar"} for st in states]
    text = json.dumps(checks.json_ready({**meta, "states": snapshots}))
    write_text_atomic(out / "fig5_episode.json", text)
    if forecast is not None:
        buffer = io.BytesIO()
        np.savez_compressed(buffer, forecast=forecast, uncertainty=uncertainty)
        write_bytes_atomic(out / "fig5_maps.npz", buffer.getvalue())


def _record(cfg, trained, actor, setup, env_cfg, out: Path) -> None:
    options = cfg.navigate
    meta = {"method": cfg.policy.method, "episode": 0, "seed": options.seed}
    if trained is None:
        env = CoopNavEnv(env_cfg)
        policy = _baseline(cfg.policy.method, options.seed)
        ep = run_episode(
            env, policy, seed=evaluation_seed(options.seed, 0), record_states=True,
            reset_policy=policy.reset,
        )  # fmt: skip
        write_recording(out, ep.states, None, None, meta)
        return
    states, forecast, uncertainty = record_episode(
        actor, setup, trained.predictor, env_cfg, options.seed, episode=0
    )
    extent = setup.window.size * setup.window.resolution
    write_recording(out, states, forecast, uncertainty, {**meta, "grid_extent_m": extent})


def _with_delay(setup, delay: int | None):
    """The policy's setup with the evaluation's message delay (the weights are unchanged)."""
    if delay is None:
        return setup
    return dataclasses.replace(
        setup,
        window=dataclasses.replace(setup.window, delay=delay),
        observation=dataclasses.replace(setup.observation, delay=delay),
    )


class _Progress:
    """A tqdm bar over a scenario's episodes with the success rate so far."""

    def __init__(self, total: int, desc: str):
        self.bar = tqdm(total=total, desc=desc, unit="ep", dynamic_ncols=True)
        self.goals = self.robots = 0

    def __call__(self, ep: EpisodeRecord) -> None:
        self.goals += sum(ep.events[a] == GOAL for a in ep.agents)
        self.robots += len(ep.agents)
        self.bar.set_postfix(SR=f"{self.goals / self.robots:.2f}", refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _scenario_result(episodes: list[EpisodeRecord], options, wall_s: float) -> dict:
    per_robot = [robot_outcomes(ep, options.personal_space) for ep in episodes]
    return {
        "episodes": len(episodes),
        "robots": sum(len(r) for r in per_robot),
        "wall_s": wall_s,
        "metrics": table2_metrics(per_robot),
        "per_robot": per_robot,  # per episode, per robot: outcome, NT, PL, AA, ITR, SD
    }


def write_trajectories(path: Path, episodes: list[EpisodeRecord]) -> None:
    """Every robot's trajectory of every episode, padded with NaN to the longest episode:
    poses (N, T+1, R, 3), velocities (N, T+1, R, 2) world frame, clearance (N, T+1, R) m,
    end_step (N, R) and event (N, R) (an index into coopuq.sim.events.EVENTS)."""
    from coopuq.io import write_bytes_atomic
    from coopuq.sim.events import EVENTS

    n, t = len(episodes), max(len(ep.poses) for ep in episodes)
    r = len(episodes[0].agents)
    arrays = {
        "poses": np.full((n, t, r, 3), np.nan),
        "velocities": np.full((n, t, r, 2), np.nan),
        "clearance": np.full((n, t, r), np.nan),
        "end_step": np.zeros((n, r), np.int64),
        "event": np.zeros((n, r), np.int8),
    }
    for k, ep in enumerate(episodes):
        steps = len(ep.poses)
        arrays["poses"][k, :steps] = ep.poses
        arrays["velocities"][k, :steps] = ep.velocities
        arrays["clearance"][k, :steps] = ep.clearance
        arrays["end_step"][k] = [ep.end_step[a] for a in ep.agents]
        arrays["event"][k] = [EVENTS.index(ep.events[a]) for a in ep.agents]
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes_atomic(path, buffer.getvalue())


def _format(scenario: str, result: dict) -> str:
    m = result["metrics"]

    def cell(key):
        v = m[key]["mean"]
        return "  n/a" if v is None else f"{v:.2f}"

    shown = "  ".join(f"{k} {cell(k)}" for k in SHOWN)
    lo, hi = m["SR"]["ci95"]
    return f"{scenario:15s} {shown}  (SR 95% [{lo:.2f}, {hi:.2f}], {result['episodes']} ep)"


def not_a_table_ii_row(cfg: RunConfig, grid: bool | None = None) -> str | None:
    """Why this (method, fusion, seed) is no Table II row, or None: a grid over fusion ×
    method × seed (experiment=table2) holds such points, and they are skipped, not failed.
    A baseline neither cooperates nor trains: in a grid (`grid`, default: this is a Hydra
    multirun) it is evaluated once, at fusion=none and rl.seed=0; a single run evaluates it
    whatever `fusion` says."""
    from coopuq.jobs.paper import in_multirun

    policy, fusion, seed = cfg.policy, cfg.fusion.mode, cfg.rl.seed
    grid = in_multirun() if grid is None else grid
    if policy.is_baseline and grid and (fusion != "none" or seed != 0):
        return (
            f"{policy.method} neither cooperates nor trains: it is evaluated once, with "
            f"fusion=none and rl.seed=0 (here fusion={fusion}, rl.seed={seed})"
        )
    if policy.is_baseline:
        return None
    if policy.uncertainty_fusion and fusion not in ("early", "late"):
        return f"{policy.method} fuses by uncertainty: it needs fusion=early or late"
    if fusion == "middle":
        return "fusion=middle is a Table I mode: no policy reads middle-fused forecasts"
    return None


def _trained_steps(policy_dir: Path) -> int | None:
    """The environment steps the policy trained for (its progress.csv's last row)."""
    from coopuq.rl.progress import read_rows

    try:
        return int(float(read_rows(policy_dir / "progress.csv")[-1]["env_steps"]))
    except (IndexError, KeyError, TypeError, ValueError, OSError):
        return None  # not recorded: the table says so


def _copy_curves(policy_dir: Path, out: Path) -> None:
    """The policy's learning curves into the job's directory, where the sweep's report finds
    them (coopuq.report.table2.copy_learning_curves)."""
    from coopuq.io import write_bytes_atomic

    curves = policy_dir / "learning_curves.png"
    if curves.is_file() and not curves.is_symlink():
        write_bytes_atomic(out / curves.name, curves.read_bytes())


def _policy_episodes(cfg: RunConfig, trained, actor, setup, env_cfg, progress) -> list:
    """A trained policy's episodes, batched over navigate.num_envs; with `viewer=foxglove`
    one env in this process, each world step streamed live (coopuq.jobs.live_view)."""
    options = cfg.navigate
    if cfg.viewer != "foxglove":
        return policy_episodes(
            actor, setup, trained.predictor, env_cfg, options.episodes, options.seed,
            options.num_envs, options.workers, on_episode=progress,
        )  # fmt: skip
    from coopuq.jobs.live_view import start_hook

    hook, view = start_hook(cfg, env_cfg)
    try:
        return policy_episodes(
            actor, setup, trained.predictor, env_cfg, options.episodes, options.seed,
            1, 0, on_episode=progress, on_world_step=hook,
        )  # fmt: skip
    finally:
        view.close()


def run(cfg: RunConfig) -> dict:
    """Evaluate `cfg.policy` on every scenario; writes metrics.json into cfg.out_dir."""
    skip = not_a_table_ii_row(cfg)
    if skip is not None:
        print(f"navigate skipped: {skip}")
        return {"job": "navigate", "skipped": skip}
    if cfg.viewer == "foxglove":
        from coopuq.data.foxglove_live import require_sdk

        require_sdk()  # before the output directory is made
    torch.set_num_threads(cfg.threads)
    options, method = cfg.navigate, cfg.policy.method
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    trained = actor = setup = None
    if not cfg.policy.is_baseline:
        from coopuq.jobs.policy import prepare

        trained = prepare(cfg)
        actor = trained.actor(cfg.rl.seed)
        setup = _with_delay(trained.setup, options.delay)
        _copy_curves(trained.directory, out)
    fusion = "none" if trained is None else trained.setup.fusion
    results = {}
    for name in options.scenarios:
        lengths = {} if options.max_steps is None else {"max_steps": options.max_steps}
        env_cfg = load_scenario(name, **lengths)
        progress = _Progress(options.episodes, f"{method} {fusion} {name}")
        start = time.perf_counter()
        try:
            if trained is None:
                episodes = baseline_episodes(method, env_cfg, options, progress, cfg)
            else:
                episodes = _policy_episodes(cfg, trained, actor, setup, env_cfg, progress)
        finally:
            progress.close()
        results[name] = _scenario_result(episodes, options, time.perf_counter() - start)
        write_trajectories(out / f"trajectories_{name}.npz", episodes)
        print(_format(name, results[name]))
        if options.record and name == options.scenarios[0]:
            _record(cfg, trained, actor, setup, env_cfg, out)
    metrics = {
        "job": "navigate",
        "method": method,
        "fusion": fusion,
        "seed": 0 if trained is None else cfg.rl.seed,
        "eval_seed": options.seed,
        "episodes": options.episodes,
        "deterministic": True,
        "privileged": method in PRIVILEGED,
        "scale": cfg.scale,
        "personal_space": options.personal_space,
        "delay": options.delay,
        "max_steps": options.max_steps,
        "policy": None if trained is None else str(trained.directory / "policy.pt"),
        "policy_env_steps": None if trained is None else _trained_steps(trained.directory),
        # how the policy was trained: its warm start's teacher (none: RL from scratch), and
        # the shipped policy's name when it came with the repository (policy.shipped)
        "warm_start": None if trained is None else trained.setup.rl.teacher.name,
        "shipped": trained.directory.name if trained is not None and cfg.policy.shipped else None,
        "trained_now": bool(trained and trained.trained_now),
        "scenarios": results,
        "elapsed_s": time.perf_counter() - t0,
    }
    write_json_atomic(out / "metrics.json", checks.json_ready(metrics), owner="navigate")
    print(f"metrics  {out / 'metrics.json'}")
    return metrics
