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
from dataclasses import dataclass, field
from pathlib import Path

import torch

from coopuq import checks
from coopuq.data.build import DatasetConfig, build_dataset
from coopuq.data.inspect import check_checksums, verify
from coopuq.data.windows import WindowConfig
from coopuq.io import write_json_atomic
from coopuq.models.checkpoint import CHECKPOINT, load_predictor
from coopuq.lit.evaluate import EvalConfig, evaluate_metrics, measure_bandwidth, measure_fps
from coopuq.lit.train import TrainConfig, train_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.pipeline.artifacts import ArtifactStore, artifact_key

TRAINED_AS = {"none": "none", "late": "none", "early": "early", "middle": "middle"}
AGGREGATES = {
    "none": ("none",),
    "late": ("max", "uncertainty"),
    "early": ("none", "uncertainty"),
    "middle": ("none",),
}


@dataclass(frozen=True)
class PredictJob:
    dataset: DatasetConfig
    predictor: PredictorConfig
    fusion: str = "early"
    aggregates: tuple[str, ...] = ()  # empty: every aggregate the mode supports
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    seed: int = 0
    dataset_workers: int = 2
    threads: int = 2
    cache_dir: Path = Path("runs/cache")
    out_dir: Path = Path("runs/predict")

    def __post_init__(self):
        if self.fusion not in TRAINED_AS:
            raise ValueError(f"fusion must be one of {sorted(TRAINED_AS)}, got {self.fusion!r}")
        for name, cls in (("train", TrainConfig), ("eval", EvalConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be a {cls.__name__}")
        checks.integer("seed", self.seed, minimum=0)
        checks.integer("threads", self.threads, minimum=1)
        checks.integer("data.workers", self.dataset_workers, minimum=1)
        bad = [a for a in self.aggregates if a not in AGGREGATES[self.fusion]]
        if bad:
            raise ValueError(
                f"fusion={self.fusion} supports aggregate in "
                f"{list(AGGREGATES[self.fusion])}, got {bad}"
            )


def window_config(job: PredictJob, fusion: str, aggregate: str) -> WindowConfig:
    env = job.dataset.env
    return WindowConfig(
        fusion=fusion,
        past=job.dataset.past,
        future=job.dataset.future,
        comm_radius=env.comm_radius,
        max_neighbors=env.max_neighbors,
        neighbor_windows=fusion in ("late", "middle") or aggregate != "none",
    )


def _strip(cfg: TrainConfig) -> dict:
    """The training fields that change the model (not logging, workers or progress bars)."""
    d = dataclasses.asdict(cfg)
    for key in ("num_workers", "logger", "progress", "accelerator", "devices"):
        d.pop(key)
    return d


def prepare(job: PredictJob) -> tuple[Path, Path, str]:
    """Build or fetch the dataset and the trained checkpoint: (dataset dir, ckpt, ds key)."""
    store = ArtifactStore(job.cache_dir)
    ds_cfg = job.dataset.to_dict()
    ds_key = artifact_key("dataset", ds_cfg)
    ds_dir = store.get_or_build(
        ds_key,
        ds_cfg,
        lambda d: build_dataset(job.dataset, d, workers=job.dataset_workers),
        check=verify,  # every episode, once, when built
        resumable=True,
        reuse_check=check_checksums,  # each reuse: shards against index.json, no decoding
    )
    trained_as = TRAINED_AS[job.fusion]
    pred_cfg = {
        "dataset": ds_key,
        "predictor": dataclasses.asdict(job.predictor),
        "fusion": trained_as,
        "train": _strip(job.train),
        "seed": job.seed,
    }
    pred_key = artifact_key(f"predictor-{trained_as}", pred_cfg)
    window = window_config(job, trained_as, "none")
    ckpt_dir = store.get_or_build(
        pred_key,
        pred_cfg,
        lambda d: train_predictor(
            ds_dir, d, job.predictor, trained_as, window, job.train, job.seed
        ),
    )
    return ds_dir, ckpt_dir / CHECKPOINT, ds_key


def run(job: PredictJob) -> dict:
    torch.set_num_threads(job.threads)
    t0 = time.perf_counter()
    out = Path(job.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ds_dir, ckpt, ds_key = prepare(job)
    trained = load_predictor(ckpt, job.predictor, TRAINED_AS[job.fusion])
    rows = []
    for aggregate in job.aggregates or AGGREGATES[job.fusion]:
        model = CooperativePredictor(job.predictor, job.fusion, aggregate)
        model.load_state_dict(trained.state_dict())
        model.eval()
        window = window_config(job, job.fusion, aggregate)
        conditions = evaluate_metrics(model, ds_dir, window, job.eval)
        fps, fps_std = measure_fps(model, ds_dir, window, job.eval)
        bandwidth = measure_bandwidth(model, ds_dir, window, aggregate, job.eval)
        rows.append(
            {
                "cooperation": job.fusion,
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
        "fusion": job.fusion,
        "seed": job.seed,
        "eval_seeds": list(job.eval.seeds),
        "rows": rows,
        "train": train_info,
        "dataset": str(ds_dir),
        "dataset_key": ds_key,
        "checkpoint": str(ckpt),
        "predictor": dataclasses.asdict(job.predictor),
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
