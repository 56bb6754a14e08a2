"""job=policy: train one Table II method's policy (MAPPO or MAPPO-Lagrangian), cached.

    coopuq job=policy fusion=early policy=coopuq        # CoopUQ: early fusion, eq. 10-11
    coopuq job=policy fusion=none policy=perception     # perception only, MAPPO

The predictor the observation needs is the predict pipeline's cached checkpoint for the same
fusion mode and scale (built if missing: coopuq.jobs.predict.prepare), loaded frozen and handed
to coopuq.rl, which never imports Lightning or the jobs. The policy itself is an artifact too,
cached under a key of every field that changes it (`policy-<method>-<hash>` in cache_dir), and
trained in place: rerunning the same command after an interruption (Ctrl-C, SIGKILL) resumes
from the newest checkpoint there. The job's own directory gets metrics.json, progress.csv and
learning_curves.png.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from coopuq import checks
from coopuq.io import write_json_atomic
from coopuq.models.checkpoint import check_state, load_predictor, load_weights_only
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.policy import Actor
from coopuq.pipeline.artifacts import ArtifactStore
from coopuq.pipeline.recipes import Recipe, artifact_config
from coopuq.rl.checkpoint import load_policy_state
from coopuq.rl.config import PolicyConfig, predictor_device
from coopuq.rl.evaluate import RATES, evaluate_policy
from coopuq.rl.progress import read_rows
from coopuq.rl.train import PolicySetup, train_policy
from coopuq.sim.scenarios import load_scenario

if TYPE_CHECKING:
    from coopuq.jobs.config import RunConfig

RESULTS = ("progress.csv", "learning_curves.png", "warm_start.csv")


def setup_for(cfg: RunConfig) -> PolicySetup:
    """The typed pieces of one run, checked against each other."""
    from coopuq.jobs.predict import window_config

    policy, fusion = cfg.policy, cfg.fusion.mode
    if fusion == "middle":
        raise ValueError("job=policy takes fusion=none, early or late (middle: Table I only)")
    if cfg.rl.rollout % cfg.algo.chunk:  # refused now, not after the first rollout
        raise ValueError(
            f"rl.rollout={cfg.rl.rollout} must be a multiple of algo.chunk={cfg.algo.chunk} "
            "(an update cuts each rollout into recurrent chunks)"
        )
    aggregate = policy.aggregate(fusion)
    env_overrides = {} if cfg.rl.max_steps is None else {"max_steps": cfg.rl.max_steps}
    env = load_scenario(cfg.rl.scenario, **env_overrides)
    if env.num_robots != cfg.dataset.env.num_robots:
        raise ValueError(
            f"scenario {cfg.rl.scenario!r} has {env.num_robots} robots, the predictor's "
            f"dataset {cfg.dataset.env.num_robots}"
        )
    window = window_config(cfg, fusion, aggregate, cfg.window.labels)
    window = dataclasses.replace(window, delay=policy.delay, max_delay=None)
    observation = policy.observation()
    frames, channels = observation.map_shape(window.past, window.future)
    net = dataclasses.replace(cfg.net, map_frames=frames, map_channels=channels)
    # eq. 12 is scaled by the decision's Δt = k·dt (coopuq.rl.decisions)
    cost = dataclasses.replace(cfg.cost, dt=env.dt * cfg.rl.decision_interval)
    rl = cfg.rl
    if policy.uses_predictor and rl.predictor_env_steps is not None:
        rl = dataclasses.replace(rl, total_env_steps=rl.predictor_env_steps)
    return PolicySetup(env, window, observation, net, cfg.algo, cost, rl, fusion, aggregate)


def policy_recipe(setup: PolicySetup, policy: PolicyConfig, predictor_key: str | None, build):
    config = {
        "method": policy.method,
        "predictor": predictor_key,
        **{f.name: artifact_config(getattr(setup, f.name)) for f in dataclasses.fields(setup)},
    }
    return Recipe(kind=f"policy-{policy.method}", config=config, build=build, resumable=True)


def loop_predictor_config(cfg: RunConfig, fusion: str) -> RunConfig:
    """`cfg` as the predict pipeline that trains the predictor in the policy's loop: fusion
    mode `fusion`, the decoder `policy.decoder` when set."""
    predictor = cfg.predictor
    if cfg.policy.decoder is not None:
        predictor = dataclasses.replace(predictor, decoder=cfg.policy.decoder)
    return dataclasses.replace(
        cfg, fusion=dataclasses.replace(cfg.fusion, mode=fusion), predictor=predictor
    )


def freeze_predictor(ckpt: Path, cfg: RunConfig, setup: PolicySetup) -> CooperativePredictor:
    """The predictor checkpoint `ckpt` (checked against the loop's config) as the frozen model
    the policy observes, on `rl.accelerator`'s device."""
    from coopuq.jobs.predict import TRAINED_AS

    predictor = loop_predictor_config(cfg, setup.fusion).predictor
    trained = load_predictor(ckpt, predictor, TRAINED_AS[setup.fusion])
    model = CooperativePredictor(predictor, setup.fusion, setup.aggregate)
    model.load_state_dict(trained.state_dict())
    model.eval().requires_grad_(False)
    return model.to(predictor_device(cfg.rl.accelerator))


def frozen_predictor(cfg: RunConfig, setup: PolicySetup) -> tuple[CooperativePredictor, str]:
    """The cached predictor of the predict pipeline for this fusion mode, frozen."""
    from coopuq.jobs.predict import prepare

    _, ckpt, _ = prepare(loop_predictor_config(cfg, setup.fusion))
    return freeze_predictor(ckpt, cfg, setup), ckpt.parent.name


@dataclasses.dataclass
class TrainedPolicy:
    """A Table II policy ready to act: its setup, its frozen predictor (None for perception),
    the cached directory holding policy.pt, and what it was trained as (for loading)."""

    setup: PolicySetup
    predictor: CooperativePredictor | None
    predictor_key: str | None
    directory: Path
    trained_as: dict
    trained_now: dict  # train_policy's summary when this call trained it, else {}

    def actor(self, seed: int, weights: str = "policy.pt") -> Actor:
        torch.manual_seed(seed)
        actor = Actor(self.setup.net)
        path = self.directory / weights
        if weights == "policy.pt":
            state = load_policy_state(path, self.trained_as, actor.state_dict())
        else:  # the warm start's actor, written by the trainer itself (tensors only)
            state = check_state(path, load_weights_only(path), actor.state_dict(), "the policy")
        actor.load_state_dict(state)
        return actor.eval()


def trained_as_for(setup: PolicySetup, predictor_key: str | None) -> dict:
    """What a policy is trained as (its checkpoint records it; a load must match it)."""
    return {
        "net": dataclasses.asdict(setup.net),
        "observation": artifact_config(setup.observation),
        "fusion": setup.fusion,
        "aggregate": setup.aggregate,
        "predictor": predictor_key,
    }


def prepare(cfg: RunConfig) -> TrainedPolicy:
    """The cached policy of `cfg` (trained, or resumed, first when it is not complete); with
    `policy.shipped=true` the repository's shipped one (coopuq.jobs.shipped)."""
    if cfg.policy.is_baseline:
        raise ValueError(
            f"policy={cfg.policy.method} is a baseline with nothing to train: "
            f"evaluate it with job=navigate"
        )
    setup = setup_for(cfg)
    if cfg.policy.shipped:
        from coopuq.jobs.shipped import load

        return load(cfg)
    predictor, predictor_key = (None, None)
    if cfg.policy.uses_predictor:
        predictor, predictor_key = frozen_predictor(cfg, setup)
    trained_as = trained_as_for(setup, predictor_key)
    summary: dict = {}

    def build(directory: Path) -> None:
        key = json.loads(json.dumps(checks.json_ready(recipe.config)))
        summary.update(train_policy(setup, directory, predictor, trained_as, key))

    recipe = policy_recipe(setup, cfg.policy, predictor_key, build)
    policy_dir = ArtifactStore(cfg.cache_dir).make(recipe)
    return TrainedPolicy(setup, predictor, predictor_key, policy_dir, trained_as, summary)


def run(cfg: RunConfig) -> dict:
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trained = prepare(cfg)
    setup, policy_dir = trained.setup, trained.directory
    for name in RESULTS:
        if (policy_dir / name).is_file():
            shutil.copyfile(policy_dir / name, out / name)
    evaluation = evaluate(cfg, trained)
    rows = read_rows(policy_dir / "progress.csv")
    last = rows[-1] if rows else {}
    metrics = {
        "job": "policy",
        "method": cfg.policy.method,
        "algo": cfg.algo.name,
        "fusion": setup.fusion,
        "aggregate": setup.aggregate,
        "obs": setup.observation.obs,
        "seed": cfg.rl.seed,
        "iterations": len(rows),
        "env_steps": int(float(last.get("env_steps", 0) or 0)),
        "final": last,
        "policy": str(policy_dir / "policy.pt"),
        "predictor": trained.predictor_key,
        "reused": not trained.trained_now,
        "eval": evaluation,
        "elapsed_s": time.perf_counter() - t0,
    }
    write_json_atomic(out / "metrics.json", checks.json_ready(metrics), owner="policy")
    print(f"policy   {policy_dir / 'policy.pt'}\nmetrics  {out / 'metrics.json'}")
    return metrics


def evaluate(cfg: RunConfig, trained: TrainedPolicy) -> dict | None:
    """SR, CR, TR of the trained policy and of the untrained one (the same initialisation)
    on rl.eval_episodes episodes of rl.eval_scenario, or None when rl.eval_episodes is 0."""
    rl = cfg.rl
    if not rl.eval_episodes:
        return None
    env = load_scenario(rl.eval_scenario)
    out = {"scenario": rl.eval_scenario}
    names = ["untrained", "trained"]
    if (trained.directory / "warm_start.pt").is_file():
        names.insert(1, "warm_start")
    for name in names:
        if name == "trained":
            actor = trained.actor(rl.seed)
        elif name == "warm_start":
            actor = trained.actor(rl.seed, "warm_start.pt")
        else:
            torch.manual_seed(rl.seed)
            actor = Actor(trained.setup.net).eval()
        t0 = time.perf_counter()
        out[name] = evaluate_policy(
            actor, trained.setup, trained.predictor, env, rl.eval_episodes, rl.eval_seed
        )
        out[name]["wall_s"] = time.perf_counter() - t0
        rates = "  ".join(f"{k} {out[name][k]:.2f}" for k in RATES)
        print(f"{name:9s} on {out[name]['episodes']} {rl.eval_scenario} episodes: {rates}")
    return out
