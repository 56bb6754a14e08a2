"""The jobs `coopuq job=NAME` runs: name → its options' node and schema, and its run function.

Every job takes the whole typed `RunConfig` (coopuq.jobs.config) and reads the shared nodes it
needs (`dataset`, `predictor`, `train`, `scenario`, ...) beside its own options node; it
returns its metrics, which it also writes to `out_dir/metrics.json` with `"job": NAME` (the
sweep callback picks a report by that field: coopuq.report.callback). A job is added here and
its options node in RunConfig; `conf/hydra/help/coopuq.yaml` lists the jobs for `--help`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from coopuq.jobs import episodes, forecast, navigate, paper, policy, predict, shipped
from coopuq.rl.config import PolicyConfig
from coopuq.typed_config import did_you_mean


@dataclass(frozen=True)
class Job:
    name: str
    node: str  # the RunConfig field holding this job's own options
    schema: type  # that node's dataclass
    run: Callable[..., dict]  # RunConfig -> metrics
    summary: str


JOBS: dict[str, Job] = {
    job.name: job
    for job in (
        Job(
            "paper",
            node="paper",
            schema=paper.PaperConfig,
            run=paper.run,
            summary="the whole pipeline of one fusion mode: Table I, policies, Table II",
        ),
        Job(
            "predict",
            node="fusion",
            schema=predict.FusionConfig,
            run=predict.run,
            summary="Table I for one fusion mode: dataset -> predictor -> evaluation",
        ),
        Job(
            "episodes",
            node="episodes",
            schema=episodes.EpisodesConfig,
            run=episodes.run,
            summary="simulate `scenario` episodes with a policy, render, print statistics",
        ),
        Job(
            "policy",
            node="policy",
            schema=PolicyConfig,
            run=policy.run,
            summary="train a Table II policy (MAPPO or MAPPO-Lagrangian), predictor in the loop",
        ),
        Job(
            "ship",
            node="policy",
            schema=PolicyConfig,
            run=shipped.run,
            summary="train (or reuse) a Table II policy and ship it under coopuq/shipped/",
        ),
        Job(
            "navigate",
            node="navigate",
            schema=navigate.NavigateConfig,
            run=navigate.run,
            summary="evaluate a Table II method (or NavMesh, ORCA) in and out of distribution",
        ),
        Job(
            "forecast",
            node="forecast",
            schema=forecast.ForecastConfig,
            run=forecast.run,
            summary="the predictor's forecasts of a recording or dataset episode, as MCAP",
        ),
    )
}


def job_named(name) -> Job:
    """The registered job `name`; anything else is a ValueError naming the known jobs."""
    if not isinstance(name, str) or name not in JOBS:
        hint = did_you_mean(name, JOBS)
        raise ValueError(f"unknown job {name!r}; {hint}known jobs: {', '.join(JOBS)}")
    return JOBS[name]


def run_job(config) -> dict:
    """Run the job `config.job` names (`config`: a RunConfig)."""
    return job_named(config.job).run(config)
