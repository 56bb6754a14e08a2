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
from coopuq.data.windows import WindowConfig
from coopuq.io import write_json_atomic
from coopuq.lit.evaluate import evaluate_metrics, measure_bandwidth, measure_fps
from coopuq.models.checkpoint import CHECKPOINT, load_predictor
from coopuq.models.cooperative import CooperativePredictor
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


def window_config(cfg: RunConfig, fusion: str, aggregate: str) -> WindowConfig:
    env = cfg.dataset.env
    return dataclasses.replace(
        cfg.window,
        fusion=fusion,
        past=cfg.dataset.past,
        future=cfg.dataset.future,
        comm_radius=env.comm_radius,
        max_neighbors=env.max_neighbors,
        neighbor_windows=fusion in ("late", "middle") or aggregate != "none",
    )


def prepare(cfg: RunConfig) -> tuple[Path, Path, str]:
    """Build or fetch the dataset and the trained checkpoint: (dataset dir, ckpt, ds key)."""
    store = ArtifactStore(cfg.cache_dir)
    dataset = dataset_recipe(cfg.dataset, cfg.workers)
    ds_dir = store.make(dataset)
    trained_as = TRAINED_AS[cfg.fusion.mode]
    predictor = predictor_recipe(
        dataset.key,
        ds_dir,
        cfg.predictor,
        trained_as,
        window_config(cfg, trained_as, "none"),
        cfg.train,
        cfg.seed,
    )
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
    rows = []
    for aggregate in cfg.fusion.aggregates or AGGREGATES[mode]:
        model = CooperativePredictor(cfg.predictor, mode, aggregate)
        model.load_state_dict(trained.state_dict())
        model.eval()
        window = window_config(cfg, mode, aggregate)
        conditions = evaluate_metrics(model, ds_dir, window, cfg.eval)
        fps, fps_std = measure_fps(model, ds_dir, window, cfg.eval)
        bandwidth = measure_bandwidth(model, ds_dir, window, aggregate, cfg.eval)
        rows.append(
            {
                "cooperation": mode,
                "aggregate": aggregate,
                "conditions": conditions,
                "fps": fps,
                "fps_std": fps_std,
                "bandwidth_MBps": bandwidth,
            }
        )
        _print_row(rows[-1])
    train_info = json.loads((ckpt.parent / "train.json").read_text())
    metrics = {
        "job": "predict",
        "fusion": mode,
        "seed": cfg.seed,
        "eval_seeds": list(cfg.eval.seeds),
        "rows": rows,
        "train": train_info,
        "dataset": str(ds_dir),
        "dataset_key": ds_key,
        "checkpoint": str(ckpt),
        "predictor": dataclasses.asdict(cfg.predictor),
        "elapsed_s": time.perf_counter() - t0,
    }
    write_json_atomic(out / "metrics.json", checks.json_ready(metrics), owner="predict")
    print(f"metrics  {out / 'metrics.json'}")
    return metrics


def _print_row(row: dict) -> None:
    c = row["conditions"]["no_delay"]
    h = len(c["ssim"]["mean"])
    line = (
        f"{row['cooperation']:6s} {row['aggregate']:11s} SSIM@1 {c['ssim']['mean'][0]:.3f} "
        f"SSIM@{h} {c['ssim']['mean'][-1]:.3f} IoU@1 {c['iou']['mean'][0]:.3f} "
        f"WMSE@1 {c['wmse']['mean'][0]:.3f}"
    )
    if "delay" in row["conditions"]:
        line += f" | 200 ms SSIM@1 {row['conditions']['delay']['ssim']['mean'][0]:.3f}"
    bw = row["bandwidth_MBps"]
    line += f" | {row['fps']:.1f} FPS" + (f", {bw:.4f} MB/s" if bw is not None else "")
    print(line)
