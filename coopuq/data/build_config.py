"""The schema of `coopuq-dataset build`, the part of `coopuq`'s config a dataset build reads.

`BuildConfig` (conf/dataset.yaml) holds the preset's name, the seed, the build processes, the
output directory and the dataset; `coopuq`'s RunConfig (coopuq.jobs.config) extends it, so
both commands read these options, and their defaults, from here. It imports no torch: a build
composes only what it reads.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from coopuq import checks, limits, typed_config
from coopuq.data.build import DatasetConfig
from coopuq.paths import config_dir

BUILD_SCHEMA = "coopuq_dataset_config"  # the ConfigStore name conf/dataset.yaml starts with
DEFAULT_OUT = "runs/datasets/${scale}-seed${seed}"


def _default_dataset() -> DatasetConfig:
    from coopuq.sim.scenarios import EnvConfig

    return DatasetConfig(env=EnvConfig())


@dataclass(frozen=True)
class BuildConfig:
    """The schema of `coopuq-dataset build` (conf/dataset.yaml), and the nodes of `coopuq`'s
    config (coopuq.jobs.config.RunConfig extends it) that a dataset build reads."""

    scale: str = "demo"  # the preset's name (conf/dataset/size/NAME.yaml sets it)
    seed: int = 0
    workers: int = 2  # dataset build processes
    out_dir: str = "runs/out"  # coopuq: Hydra's run directory; coopuq-dataset build: out=
    dataset: DatasetConfig = field(default_factory=_default_dataset)

    def __post_init__(self):
        checks.integer("seed", self.seed, minimum=0, maximum=limits.SEED)
        checks.integer("workers", self.workers, minimum=1, maximum=limits.PROCESSES)


def scale_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "scale").glob("*.yaml"))


def compose_build(overrides: list[str]) -> BuildConfig:
    """The typed config of `coopuq-dataset build OVERRIDES`: `out=DIR` is its `out_dir`, and
    `scale=NAME` picks the dataset size of the `coopuq` preset NAME (conf/dataset/size/)."""
    outs = [o.partition("=")[2] for o in overrides if o.startswith("out=")]
    if outs and outs[-1].strip().lower() in ("", "null"):  # Hydra reads `null` as None
        value = None if outs[-1].strip() else outs[-1]
        raise ValueError(f"out= must name the dataset directory, got {value!r}")
    rest = [o for o in overrides if not o.startswith("out=")]
    scales = [o.partition("=")[2] for o in rest if o.startswith("scale=")]
    for scale in scales:
        if scale not in scale_names():
            raise ValueError(f"scale={scale!r}: choose one of {scale_names()}")
    rest = [o for o in rest if not o.startswith("scale=")] + [f"dataset/size={s}" for s in scales]
    typed_config.store(BUILD_SCHEMA, BuildConfig)
    return typed_config.compose("dataset", [*rest, f"out_dir={outs[-1] if outs else DEFAULT_OUT}"])
