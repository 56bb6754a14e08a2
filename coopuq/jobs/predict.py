"""The prediction job (Table I): dataset (cached) → training (cached) → evaluation → metrics.

One job per fusion mode. The dataset is built once for all jobs of a sweep; training depends
only on what the model learns from (late fusion trains the same single-robot backbone as no
cooperation, so the two share one checkpoint); every aggregate of the job's mode is evaluated
with and without delay and with localisation noise.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import torch

from coopuq import checks
from coopuq.data.index import load_index
from coopuq.data.schema import LABELS_WORLD
from coopuq.data.windows import WindowConfig
from coopuq.io import write_json_atomic
from coopuq.lit.evaluate import evaluate_metrics, measure_bandwidth, measure_fps
from coopuq.lit.train import training_labels
from coopuq.machine import describe_machine
from coopuq.models.checkpoint import CHECKPOINT, load_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.persistence import PersistencePredictor
from coopuq.pipeline.artifacts import ArtifactStore
from coopuq.pipeline.recipes import dataset_recipe, predictor_recipe

if TYPE_CHECKING:
    from coopuq.jobs.config import RunConfig

TRAINED_AS = {"none": "none", "late": "none", "early": "early", "middle": "middle"}
AGGREGATES = {
    "none": ("none",),
    "late": ("max", "uncertainty"),
    "early": ("none", "uncertainty"),
    "middle": ("none",),
}
# The window fields this job sets, and the option each comes from
JOB_WINDOW_FIELDS = {
    "fusion": "fusion.mode",
    "past": "dataset.past",
    "future": "dataset.future",
    "comm_radius": "dataset.env.comm_radius",
    "max_neighbors": "dataset.env.max_neighbors",
    "neighbor_windows": "fusion.mode and fusion.aggregates",
    "delay": "eval.delay",
    "max_delay": "train.max_delay",
    "pose_noise": "eval.pose_noise",
    "heading_noise": "eval.heading_noise",
    "labels": "train.labels (training) and eval.labels (Table I)",
    "extra_labels": "eval.oracle",
}


@dataclass(frozen=True)
class FusionConfig:
    """The predictor's cooperation, the `fusion` group: job=predict's own options."""

    mode: str = "early"  # none, early, late or middle
    aggregates: tuple[str, ...] = ()  # empty: every aggregate the mode supports

    def __post_init__(self):
        checks.tuples_from_lists(self)
        if self.mode not in TRAINED_AS:
            raise ValueError(f"fusion.mode must be one of {sorted(TRAINED_AS)}, got {self.mode!r}")
        bad = [a for a in self.aggregates if a not in AGGREGATES[self.mode]]
        if bad:
            raise ValueError(
                f"fusion={self.mode} supports aggregate in {list(AGGREGATES[self.mode])}, got {bad}"
            )


def check(cfg: RunConfig) -> None:
    """What the nodes must agree on for this job (each node checked itself already)."""
    for name in ("past", "future"):
        mine, data = getattr(cfg.predictor, name), getattr(cfg.dataset, name)
        if mine != data:
            raise ValueError(
                f"predictor.{name} ({mine}) must equal dataset.{name} ({data}): "
                f"set dataset.{name}, the window both use"
            )
    default = WindowConfig()
    for name, source in JOB_WINDOW_FIELDS.items():
        if getattr(cfg.window, name) != getattr(default, name):
            raise ValueError(f"window.{name} is set by {source}; leave it out")


def window_config(
    cfg: RunConfig, fusion: str, aggregate: str, labels: str, extra_labels: tuple[str, ...] = ()
) -> WindowConfig:
    env = cfg.dataset.env
    return dataclasses.replace(
        cfg.window,
        fusion=fusion,
        past=cfg.dataset.past,
        future=cfg.dataset.future,
        comm_radius=env.comm_radius,
        max_neighbors=env.max_neighbors,
        neighbor_windows=fusion in ("late", "middle") or aggregate != "none",
        labels=labels,
        extra_labels=extra_labels,
    )


def evaluation_data(cfg: RunConfig, ds_dir: Path) -> tuple[Path, tuple[str, ...]]:
    """The dataset Table I is scored on (the built test split, or `eval.dataset`, e.g. an
    imported recording) and the extra label sets it supports (`oracle` needs a world)."""
    root = Path(cfg.eval.dataset) if cfg.eval.dataset is not None else ds_dir
    index = load_index(root)  # a one-line error naming the directory if it is not a dataset
    if cfg.eval.split not in index["splits"]:
        raise ValueError(
            f"{root}: no split {cfg.eval.split!r} to evaluate on (eval.split); "
            f"splits: {list(index['splits'])}"
        )
    has_world = index.get("labels", LABELS_WORLD) == LABELS_WORLD
    if cfg.eval.labels == "oracle" and not has_world:
        raise ValueError(
            f"{root}: a real recording has no true occupancy; use eval.labels=fused_scans"
        )
    extra = ("oracle",) if cfg.eval.oracle and has_world and cfg.eval.labels != "oracle" else ()
    return root, extra


def _predictor_recipe(cfg: RunConfig, dataset_key: str, ds_dir: Path):
    trained_as = TRAINED_AS[cfg.fusion.mode]
    return predictor_recipe(
        dataset_key,
        ds_dir,
        cfg.predictor,
        trained_as,
        window_config(cfg, trained_as, "none", training_labels(cfg.train, trained_as)),
        cfg.train,
        cfg.seed,
    )


def predictor_key(cfg: RunConfig) -> str:
    """The cache key of `cfg`'s predictor, computed without building anything."""
    dataset = dataset_recipe(cfg.dataset, cfg.workers)
    return _predictor_recipe(cfg, dataset.key, Path(cfg.cache_dir) / dataset.key).key


def prepare(cfg: RunConfig) -> tuple[Path, Path, str]:
    """Build or fetch the dataset and the trained checkpoint: (dataset dir, ckpt, ds key)."""
    store = ArtifactStore(cfg.cache_dir)
    dataset = dataset_recipe(cfg.dataset, cfg.workers)
    ds_dir = store.make(dataset)
    predictor = _predictor_recipe(cfg, dataset.key, ds_dir)
    return ds_dir, store.make(predictor) / CHECKPOINT, dataset.key


def run(cfg: RunConfig) -> dict:
    check(cfg)
    mode = cfg.fusion.mode
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ds_dir, ckpt, ds_key = prepare(cfg)
    trained = load_predictor(ckpt, cfg.predictor, TRAINED_AS[mode])
    eval_root, extra_labels = evaluation_data(cfg, ds_dir)
    rows = []
    for aggregate in cfg.fusion.aggregates or AGGREGATES[mode]:
        model = CooperativePredictor(cfg.predictor, mode, aggregate)
        model.load_state_dict(trained.state_dict())
        model.eval()
        window = window_config(cfg, mode, aggregate, cfg.eval.labels, extra_labels)
        conditions, by_labels = evaluate_metrics(
            model, eval_root, window, cfg.eval, split=cfg.eval.split
        )
        fps, fps_spread = measure_fps(model, eval_root, window, cfg.eval)
        bandwidth = measure_bandwidth(model, eval_root, window, aggregate, cfg.eval)
        rows.append(
            {
                "cooperation": mode,
                "aggregate": aggregate,
                "decoder": cfg.predictor.decoder,
                "conditions": conditions,
                **by_labels,
                "fps": fps,  # median over timed repeats
                "fps_spread": list(fps_spread),  # (min, max) over them
                "bandwidth_MBps": bandwidth,
            }
        )
        _print_row(rows[-1])
    if cfg.eval.persistence and mode in PERSISTENCE:
        rows.append(_persistence_row(cfg, eval_root, extra_labels))
        _print_row(rows[-1])
    train_info = json.loads((ckpt.parent / "train.json").read_text())
    metrics = {
        "job": "predict",
        "fusion": mode,
        "seed": cfg.seed,
        "eval_seeds": list(cfg.eval.seeds),
        "labels": cfg.eval.labels,
        "evaluated_on": str(eval_root),
        "rows": rows,
        "train": train_info,
        "train_batch_size": cfg.train.batch_size,
        "eval_windows": cfg.eval.windows,
        "scale": cfg.scale,
        "machine": describe_machine(torch.get_num_threads()),  # behind the FPS column
        "dataset": str(ds_dir),
        "dataset_key": ds_key,
        "checkpoint": str(ckpt),
        "predictor": dataclasses.asdict(cfg.predictor),
        "elapsed_s": time.perf_counter() - t0,
    }
    write_json_atomic(out / "metrics.json", checks.json_ready(metrics), owner="predict")
    print(f"metrics  {out / 'metrics.json'}")
    return metrics


# job mode -> (the aggregate of its persistence baseline, that row's `aggregate` in Table I)
PERSISTENCE = {"none": ("none", "none"), "early": ("none", "early"), "late": ("max", "max")}


def _persistence_row(cfg: RunConfig, root: Path, extra_labels: tuple[str, ...]) -> dict:
    """The last observed grid held over the horizon, for the job's mode (own grids for none,
    early-fused grids for early, the max of the warped grids for late)."""
    fusion = cfg.fusion.mode
    aggregate, row_name = PERSISTENCE[fusion]
    model = PersistencePredictor(cfg.dataset.future, fusion, aggregate)
    window = window_config(cfg, fusion, aggregate, cfg.eval.labels, extra_labels)
    conditions, by_labels = evaluate_metrics(model, root, window, cfg.eval, split=cfg.eval.split)
    return {
        "cooperation": "persistence",
        "aggregate": row_name,
        "decoder": None,
        "conditions": conditions,
        **by_labels,
        "fps": None,
        "bandwidth_MBps": None,
    }


def _print_row(row: dict) -> None:
    """One line per variant: the paper's definitions as Table I's paper columns use them (the
    authors' global SSIM and WMSE, IoU at 0.5) at horizon 1 and h without delay, then the
    200 ms delay and the cost."""
    c = row["conditions"]["no_delay"]
    h = len(c["ssim"]["mean"])

    def at(cond: dict, key: str) -> str:
        return f"{cond[key]['mean'][0]:.3f}/{cond[key]['mean'][-1]:.3f}"

    name = row["cooperation"] + ("" if row["aggregate"] == "none" else f" {row['aggregate']}")
    if row.get("decoder") == "direct":
        name += " (direct)"
    line = (
        f"{name:26s} @1/@{h}  SSIM {at(c, 'ssim_authors')}  IoU {at(c, 'iou_authors')}  "
        f"WMSE {at(c, 'wmse_authors')}"
    )
    if "delay" in row["conditions"]:
        line += f"  | 200 ms SSIM {at(row['conditions']['delay'], 'ssim_authors')}"
    if row.get("fps") is not None:
        line += f"  | {row['fps']:.1f} FPS"
    if row.get("bandwidth_MBps") is not None:
        line += f", {row['bandwidth_MBps']:.4f} MB/s"
    print(line)
