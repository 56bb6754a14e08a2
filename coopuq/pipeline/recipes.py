"""Artifact recipes: the config that defines an artifact → its cache key, and how to build it.

A recipe's config is every field of the config dataclasses that changes the artifact. A field
that does not (logging, worker counts, progress bars, accelerator and devices) is marked where
it is declared, `field(default=..., metadata={"artifact": False})`, and left out here: changing
it reuses the cached artifact. Recipes only describe; `coopuq.jobs` builds what is missing
(`ArtifactStore.make`), and everything else only loads what was built.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from coopuq.data.build import DatasetConfig, build_dataset
from coopuq.data.inspect import check_checksums, verify
from coopuq.data.windows import WindowConfig
from coopuq.lit.train import TrainConfig, train_predictor
from coopuq.models.checkpoint import check_predictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.pipeline.artifacts import Check, artifact_key

ARTIFACT = "artifact"  # the field metadata key; False: the field does not change the artifact


def changes_artifact(f: dataclasses.Field) -> bool:
    return f.metadata.get(ARTIFACT, True) is not False


def artifact_config(value):
    """`value` (a config dataclass, or what one holds) as plain JSON data without the fields
    marked `metadata={"artifact": False}`, at any depth."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: artifact_config(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if changes_artifact(f)
        }
    if isinstance(value, dict):
        return {str(k): artifact_config(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [artifact_config(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


@dataclass(frozen=True)
class Recipe:
    """An artifact: the config that defines it (its key) and how to build it in a directory."""

    kind: str  # the key's prefix: dataset, predictor-early, ...
    config: dict  # artifact_config(...) of what defines it
    build: Callable[[Path], object]
    check: Check | None = None  # run once on what `build` wrote
    resumable: bool = False  # `build` may finish what an interrupted build left
    reuse_check: Check | None = None  # run on each reuse (default: `check`)

    @property
    def key(self) -> str:
        return artifact_key(self.kind, self.config)


def dataset_recipe(cfg: DatasetConfig, workers: int) -> Recipe:
    """A simulated dataset; `workers` build processes (the bytes do not depend on them)."""
    return Recipe(
        kind="dataset",
        config=artifact_config(cfg),
        build=lambda out: build_dataset(cfg, out, workers=workers),
        check=verify,  # every episode, once, when built
        resumable=True,
        reuse_check=check_checksums,  # each reuse: shards against index.json, no decoding
    )


def predictor_recipe(
    dataset_key: str,
    dataset_dir: Path,
    predictor: PredictorConfig,
    trained_as: str,
    window: WindowConfig,
    train: TrainConfig,
    seed: int,
) -> Recipe:
    """A predictor trained as `trained_as` on the windows `window` cuts from the dataset
    `dataset_key` (built in `dataset_dir`): its checkpoint `model.pt` and `train.json`."""
    return Recipe(
        kind=f"predictor-{trained_as}",
        config={
            "dataset": dataset_key,
            "predictor": artifact_config(predictor),
            "fusion": trained_as,
            "window": artifact_config(window),
            "train": artifact_config(train),
            "seed": seed,
        },
        build=lambda out: train_predictor(
            dataset_dir, out, predictor, trained_as, window, train, seed
        ),
        check=check_predictor,  # finite weights: a loss gone NaN is never marked done
    )
