"""Training one predictor with Lightning: seeds, logging, checkpoint."""

from __future__ import annotations

import dataclasses
import json
import logging
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import lightning as L

from coopuq.data.windows import WindowConfig
from coopuq.lit.datamodule import WindowDataModule
from coopuq.lit.module import PredictorModule
from coopuq.models.sogmp import PredictorConfig

CHECKPOINT = "model.ckpt"


@dataclass(frozen=True)
class TrainConfig:
    max_steps: int = 2000
    max_time_s: float | None = None  # stop earlier if this much wall time has passed
    batch_size: int = 32
    lr: float = 2e-3
    max_delay: int = 2  # neighbour data 0..max_delay steps stale during training
    val_every: int = 500  # steps between validations
    val_windows: int = 512
    num_workers: int = 0
    logger: str = "csv"  # csv, wandb (offline unless WANDB_MODE says otherwise) or none
    accelerator: str = "auto"
    devices: int | str = 1  # > 1 GPUs: Lightning DDP
    progress: bool = True  # the progress bar


def _logger(kind: str, out: Path):
    if kind == "csv":
        return L.pytorch.loggers.CSVLogger(str(out), name="logs", version="")
    if kind == "wandb":
        try:
            import wandb  # noqa: F401
        except ImportError as err:
            raise ValueError("logger=wandb needs `pip install coopuq[wandb]`") from err
        import os

        offline = os.environ.get("WANDB_MODE", "offline") == "offline"
        return L.pytorch.loggers.WandbLogger(save_dir=str(out), project="coopuq", offline=offline)
    if kind == "none":
        return False
    raise ValueError(f"train.logger must be csv, wandb or none, got {kind!r}")


def train_predictor(
    root: Path,
    out: Path,
    predictor: PredictorConfig,
    fusion: str,
    window: WindowConfig,
    cfg: TrainConfig,
    seed: int,
) -> Path:
    """Train on `root`'s train split; writes `out/model.ckpt` and `out/train.json`."""
    L.seed_everything(seed, workers=True, verbose=False)
    logging.getLogger("lightning.pytorch").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=".*LeafSpec.*")
    warnings.filterwarnings("ignore", message=".*does not have many workers.*")
    out = Path(out)
    module = PredictorModule(dataclasses.asdict(predictor), fusion, lr=cfg.lr)
    data = WindowDataModule(
        root,
        window,
        batch_size=cfg.batch_size,
        num_workers=cfg.num_workers,
        max_delay=cfg.max_delay,
        val_windows=cfg.val_windows,
        seed=seed,
    )
    trainer = L.Trainer(
        max_steps=cfg.max_steps,
        max_time={"seconds": cfg.max_time_s} if cfg.max_time_s else None,
        val_check_interval=min(cfg.val_every, cfg.max_steps),
        check_val_every_n_epoch=None,
        limit_val_batches=None,
        num_sanity_val_steps=0,
        logger=_logger(cfg.logger, out),
        enable_checkpointing=False,
        enable_progress_bar=cfg.progress,
        enable_model_summary=False,
        accelerator=cfg.accelerator,
        devices=cfg.devices,
        deterministic=True,
        default_root_dir=str(out),
    )
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=data)
    elapsed = time.perf_counter() - t0
    path = out / CHECKPOINT
    trainer.save_checkpoint(str(path))
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    (out / "train.json").write_text(
        json.dumps(
            {
                "steps": trainer.global_step,
                "time_s": elapsed,
                "metrics": metrics,
                "parameters": sum(p.numel() for p in module.model.parameters()),
            },
            indent=2,
        )
    )
    return path
