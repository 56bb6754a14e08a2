"""The typed config of `coopuq`: one node per concern, each one of the project's dataclasses.

`RunConfig` is the schema of `conf/config.yaml`, registered in Hydra's ConfigStore (as
BenchMARL does) with the core's own config dataclasses as its nodes, and checked as it
composes (coopuq.typed_config). A field added to one of those dataclasses is an option at
once, with its default, and nothing else to write.

Groups (`conf/<group>/` or the ConfigStore): `scenario` (EnvConfig), `dataset` (DatasetConfig;
its world is a scenario too, its size `dataset/size`), `predictor` (PredictorConfig's
presets), `train` (TrainConfig), `eval` (EvalConfig), `fusion` (FusionConfig); the `scale`
presets set them; `window` (WindowConfig) and `episodes` (job=episodes) are plain nodes.
job=policy reads `policy` (PolicyConfig, one YAML per Table II method, which also picks
`algo`), `algo` (AlgoConfig: mappo, mappo_lag), `net` (PolicyNetConfig's presets), `cost`
(eq. 12) and `rl` (RLConfig); job=navigate `navigate` (NavigateConfig) and the same `policy`;
job=forecast `forecast` (ForecastConfig) beside job=predict's nodes; `viewer` and `live`
(LiveConfig) the live Foxglove view of job=episodes and job=navigate. The nodes
`coopuq-dataset build` shares (scale, seed, workers, out_dir, dataset) are its own schema,
coopuq.data.build_config.BuildConfig, which RunConfig extends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from omegaconf import DictConfig

from coopuq import checks, limits, typed_config
from coopuq.data.build_config import BuildConfig
from coopuq.data.windows import WindowConfig
from coopuq.jobs.episodes import EpisodesConfig
from coopuq.jobs.forecast import ForecastConfig
from coopuq.jobs.groups import SCHEMA, STORED_GROUPS
from coopuq.jobs.live_view import LiveConfig
from coopuq.jobs.navigate import NavigateConfig
from coopuq.jobs.paper import PaperConfig
from coopuq.jobs.predict import FusionConfig
from coopuq.lit.evaluate import EvalConfig
from coopuq.lit.train import TrainConfig
from coopuq.models.policy import PolicyNetConfig
from coopuq.models.sogmp import PredictorConfig
from coopuq.rl.config import AlgoConfig, PolicyConfig, RLConfig
from coopuq.rl.cost import CostConfig
from coopuq.sim.scenarios import EnvConfig

VIEWERS = ("none", "foxglove")
VIEWER_JOBS = ("episodes", "navigate")  # the jobs that run episodes a viewer can watch


@dataclass(frozen=True)
class RunConfig(BuildConfig):
    """Everything a job may read; each job reads the nodes it needs (coopuq.jobs.registry)."""

    job: str = "paper"  # coopuq.jobs.registry.JOBS
    threads: int = 2  # torch threads (2 is fastest on a 2-core machine)
    cache_dir: str = "runs/cache"  # datasets and checkpoints, keyed by their recipe
    scenario: EnvConfig = field(default_factory=EnvConfig)  # the world of job=episodes
    window: WindowConfig = field(default_factory=WindowConfig)  # the predictor's grids
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    episodes: EpisodesConfig = field(default_factory=EpisodesConfig)  # job=episodes
    viewer: str = "none"  # job=episodes|navigate: foxglove streams the episodes live (`live`)
    live: LiveConfig = field(default_factory=LiveConfig)  # viewer=foxglove: address, pace
    forecast: ForecastConfig = field(default_factory=ForecastConfig)  # job=forecast
    policy: PolicyConfig = field(default_factory=PolicyConfig)  # job=policy: a Table II method
    algo: AlgoConfig = field(default_factory=AlgoConfig)  # job=policy: MAPPO(-Lagrangian)
    net: PolicyNetConfig = field(default_factory=PolicyNetConfig.demo)  # the policy's widths
    cost: CostConfig = field(default_factory=CostConfig)  # eq. 12
    rl: RLConfig = field(default_factory=RLConfig)  # job=policy: the training run
    navigate: NavigateConfig = field(default_factory=NavigateConfig)  # job=navigate
    paper: PaperConfig = field(default_factory=PaperConfig)  # job=paper: the whole pipeline

    def __post_init__(self):
        from coopuq.jobs.registry import job_named

        super().__post_init__()
        job_named(self.job)
        checks.integer("threads", self.threads, minimum=1, maximum=limits.PROCESSES)
        checks.choice("viewer", self.viewer, VIEWERS)
        if self.viewer != "none" and self.job not in VIEWER_JOBS:
            raise ValueError(
                f"viewer={self.viewer}: only job={'|'.join(VIEWER_JOBS)} run episodes to watch "
                f"(here job={self.job})"
            )
        if not isinstance(self.cache_dir, str) or not self.cache_dir.strip():
            raise ValueError(
                f"cache_dir must name a directory (it holds datasets and checkpoints), "
                f"got {self.cache_dir!r}"
            )


def register() -> None:
    """Store the schema and the groups that have no YAML files (coopuq.jobs.groups) in Hydra's
    ConfigStore (idempotent). The predictor presets are PredictorConfig's classmethods, not
    copies of their values."""
    typed_config.store(SCHEMA, RunConfig)
    for name in STORED_GROUPS["predictor"]:
        typed_config.store(name, getattr(PredictorConfig, name)(), group="predictor")
    for name in STORED_GROUPS["net"]:
        typed_config.store(name, getattr(PolicyNetConfig, name)(), group="net")
    for group, schema in (("train", TrainConfig), ("eval", EvalConfig)):
        (name,) = STORED_GROUPS[group]
        typed_config.store(name, schema, group=group)


def compose(overrides: list[str]) -> RunConfig:
    """The typed config of `coopuq OVERRIDES`, composed without running anything (`out_dir`,
    Hydra's run directory under `coopuq`, must be among the overrides)."""
    register()
    return typed_config.compose("config", overrides)


def to_run_config(cfg: DictConfig) -> RunConfig:
    """The composed config of `coopuq` as typed objects (coopuq.typed_config.to_typed)."""
    return typed_config.to_typed(cfg)
