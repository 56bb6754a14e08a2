"""job=paper (the default): the paper's pipeline for one cooperation mode, end to end.

    python -m coopuq.run -m fusion=early,late,none          # make demo: Table I and Table II

Per fusion mode, in one process, each stage in its own subdirectory of the job's directory
(each writes the metrics.json its reporter reads, so the sweep's report finds them all):
`predict/`: Table I's rows of the mode (the cached dataset, the trained predictor, its test
evaluation); `navigate-<method>-seed<k>/`: each of `paper.methods` trained (cached, resumable)
and evaluated in and out of distribution (coopuq.jobs.navigate); with fusion=none also
`navigate-<baseline>/` for each of `paper.baselines`. Without cooperation `coopuq` (eq. 10-11
needs neighbours) is replaced by `cmarl_uncertainty`, the paper's no-cooperation row.
`paper.policy_decoder=direct` gives the policies a predictor with the authors' one-shot
decoder (5x cheaper per forecast than Table I's autoregressive default; trained by the predict
pipeline and cached like it): what lets the demo run predictor-in-the-loop policies on a
laptop.
A single run (no -m) writes its own Table I / Table II into its directory.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from coopuq import checks, limits
from coopuq.io import write_json_atomic
from coopuq.jobs.methods import method_config, method_names
from coopuq.models.sogmp import DECODERS

if TYPE_CHECKING:
    from coopuq.jobs.config import RunConfig

NO_COOPERATION = {"coopuq": "cmarl_uncertainty"}  # what a method becomes with fusion=none


@dataclass(frozen=True)
class PaperConfig:
    """job=paper's options (node `paper`)."""

    table1: bool = True  # the predictor's Table I rows of the mode
    methods: tuple[str, ...] = ("coopuq",)  # trained and evaluated per mode
    baselines: tuple[str, ...] = ("navmesh",)  # evaluated once, in the fusion=none job
    seeds: tuple[int, ...] = (0,)  # the policies' training seeds (rl.seed)
    policy_env_steps: int | None = None  # each policy's training budget (None: rl.total_env_steps)
    episodes: int | None = None  # evaluation episodes per scenario (None: navigate.episodes)
    max_steps: int | None = None  # evaluation episode length (None: navigate.max_steps)
    # the decoder of the predictor the policies observe (None: predictor.decoder, Table I's)
    policy_decoder: str | None = None
    # the learned rows use the repository's shipped policies where one matches (coopuq.jobs.
    # shipped; trained at the full preset budget, so policy_env_steps does not apply to them)
    pretrained: bool = True

    def __post_init__(self):
        checks.tuples_from_lists(self)
        checks.flag("paper.table1", self.table1)
        checks.flag("paper.pretrained", self.pretrained)
        known = method_names()
        for field in ("methods", "baselines"):
            for name in getattr(self, field):
                if name not in known:
                    raise ValueError(f"paper.{field}: unknown method {name!r}; known: {known}")
        if not self.seeds:
            raise ValueError("paper.seeds must list at least one training seed")
        for seed in self.seeds:
            checks.integer("paper.seeds", seed, minimum=0, maximum=limits.SEED)
        if self.policy_decoder is not None:
            checks.choice("paper.policy_decoder", self.policy_decoder, DECODERS)
        bounds = {"policy_env_steps": 10**12, "episodes": limits.EPISODES}
        for name in ("policy_env_steps", "episodes", "max_steps"):
            if getattr(self, name) is not None:
                most = bounds.get(name, limits.EPISODE_STEPS)
                checks.integer(f"paper.{name}", getattr(self, name), minimum=1, maximum=most)


def stages(cfg: RunConfig) -> list[tuple[str, str, RunConfig]]:
    """(name, job, config) of every stage of this mode's pipeline, in order."""
    from coopuq.jobs.registry import job_named

    out, mode, options = Path(cfg.out_dir), cfg.fusion.mode, cfg.paper
    plan = []
    navigate = cfg.navigate
    for name in ("episodes", "max_steps"):
        if getattr(options, name) is not None:
            navigate = dataclasses.replace(navigate, **{name: getattr(options, name)})
    predictor = cfg.predictor
    if options.policy_decoder is not None:
        predictor = dataclasses.replace(predictor, decoder=options.policy_decoder)
    budget = {}
    if options.policy_env_steps is not None:
        # one budget for every method here, the predictor's in the loop too
        budget = {"total_env_steps": options.policy_env_steps, "predictor_env_steps": None}

    def add(name: str, job: str, **changes) -> None:
        changes.setdefault("navigate", navigate)
        sub = dataclasses.replace(cfg, job=job, out_dir=str(out / name), **changes)
        job_named(job)
        plan.append((name, job, sub))

    if options.table1:
        add("predict", "predict")
    if mode == "middle":  # a Table I mode only: no policy reads middle-fused forecasts
        return plan
    for method in options.methods:
        if mode == "none":
            method = NO_COOPERATION.get(method, method)
        policy, algo = method_config(method, cfg.policy, cfg.algo)
        if policy.is_baseline:
            raise ValueError(f"paper.methods: {method} is a baseline; list it in paper.baselines")
        for seed in options.seeds:
            rl = dataclasses.replace(cfg.rl, seed=seed, **budget)
            shipped = _shipped(cfg, policy, algo, seed) if options.pretrained else None
            if shipped is not None:
                policy_, rl_ = shipped
                add(f"navigate-{method}-seed{seed}", "navigate", policy=policy_, algo=algo, rl=rl_)
                continue
            add(
                f"navigate-{method}-seed{seed}",
                "navigate",
                policy=policy,
                algo=algo,
                rl=rl,
                predictor=predictor,
            )
    if mode == "none":
        for name in options.baselines:
            policy, algo = method_config(name, cfg.policy, cfg.algo)
            add(f"navigate-{name}", "navigate", policy=policy, algo=algo)
    return plan


def _shipped(cfg: RunConfig, policy, algo, seed: int):
    """(policy, rl) of a stage that evaluates the shipped policy of this method, mode and seed
    (at the preset's own budget), or None, with a line saying why, when none matches."""
    from coopuq.jobs import shipped

    sub = dataclasses.replace(
        cfg, policy=dataclasses.replace(policy, shipped=True), algo=algo,
        rl=dataclasses.replace(cfg.rl, seed=seed),
    )  # fmt: skip
    reason = shipped.mismatch(sub)
    if reason is None:
        print(f"paper: {shipped.shipped_name(sub)}: the shipped policy (paper.pretrained=true)")
        return sub.policy, sub.rl
    print(f"paper: {shipped.shipped_name(sub)}: {reason}; training it at this preset's budget")
    return None


def run(cfg: RunConfig) -> dict:
    from coopuq.jobs.registry import run_job
    from coopuq.report.callback import report_sweep

    t0 = time.perf_counter()
    plan = stages(cfg)
    done = []
    for k, (name, job, sub) in enumerate(plan, 1):
        so_far = time.perf_counter() - t0
        print(f"== stage {k}/{len(plan)}: {name} (job={job}), {so_far:.0f} s so far")
        start = time.perf_counter()
        run_job(sub)
        done.append({"stage": name, "job": job, "wall_s": time.perf_counter() - start})
    metrics = {
        "job": "paper",
        "fusion": cfg.fusion.mode,
        "scale": cfg.scale,
        "stages": done,
        "elapsed_s": time.perf_counter() - t0,
    }
    write_json_atomic(Path(cfg.out_dir) / "metrics.json", checks.json_ready(metrics), owner="paper")
    if not in_multirun():
        report_sweep(Path(cfg.out_dir))
    walls = ", ".join(f"{d['stage']} {d['wall_s']:.0f} s" for d in done)
    total = metrics["elapsed_s"]
    print(f"paper    {cfg.fusion.mode}: {len(done)} stages in {total:.0f} s ({walls})")
    return metrics


def in_multirun() -> bool:
    """Whether this job is one of a Hydra multirun (whose callback reports the whole sweep)."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except (ImportError, ValueError):
        return False
