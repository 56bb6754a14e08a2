"""Training one predictor with Lightning: seeds, logging, a weights-only checkpoint.

Lightning is imported only when training runs: `TrainConfig` is part of the typed config that
every `coopuq` command composes, and importing Lightning takes seconds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import signal
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from coopuq import checks, limits
from coopuq.data.windows import WindowConfig
from coopuq.io import write_json_atomic
from coopuq.models.checkpoint import CHECKPOINT, save_predictor
from coopuq.models.sogmp import PredictorConfig

if TYPE_CHECKING:
    import lightning as L

    from coopuq.lit.datamodule import WindowDataModule
    from coopuq.lit.module import PredictorModule

__all__ = [
    "CHECKPOINT",
    "LABELS_PER_MODE",
    "LOGGERS",
    "TRAINING_LABELS",
    "TrainConfig",
    "train_predictor",
    "training_labels",
]

LOGGERS = ("csv", "wandb", "none")
TRAINING_LABELS = ("per_mode", "fused_scans", "own_scans", "oracle")
# per_mode: what each trained backbone can see (the authors' code)
LABELS_PER_MODE = {"none": "own_scans", "early": "fused_scans", "middle": "fused_scans"}


def training_labels(cfg: TrainConfig, trained_as: str) -> str:
    """The label set a backbone trained as `trained_as` (none, early, middle) learns."""
    return LABELS_PER_MODE[trained_as] if cfg.labels == "per_mode" else cfg.labels


@dataclass(frozen=True)
class TrainConfig:
    max_steps: int = 2000
    max_time_s: float | None = None  # a guard only: stops a run that takes far too long, and
    # says so, since a model stopped on wall time depends on how busy the machine was
    batch_size: int = 32
    lr: float = 2e-3
    max_delay: int = 2  # neighbour data 0..max_delay steps stale during training
    val_every: int = 500  # steps between validations
    val_windows: int = 512
    # how training runs, not what it learns: not part of the checkpoint's cache key
    num_workers: int = field(default=0, metadata={"artifact": False})
    # csv, wandb (offline unless WANDB_MODE says otherwise) or none
    logger: str = field(default="csv", metadata={"artifact": False})
    accelerator: str = field(default="auto", metadata={"artifact": False})
    devices: int | str = field(default=1, metadata={"artifact": False})  # > 1 GPUs: DDP
    progress: bool = field(default=True, metadata={"artifact": False})  # the progress bar
    # What the model learns to forecast: `per_mode` (the authors' protocol: none and the ego
    # model of late fusion learn their own future scans, early and middle the team's fused
    # future scans), or one label set for every mode.
    labels: str = "per_mode"

    def __post_init__(self):
        for name in ("max_steps", "val_every", "val_windows"):
            checks.integer(f"train.{name}", getattr(self, name), minimum=1, maximum=10**9)
        checks.integer("train.batch_size", self.batch_size, minimum=1, maximum=65_536)
        checks.integer("train.max_delay", self.max_delay, minimum=0, maximum=limits.FRAMES)
        checks.integer("train.num_workers", self.num_workers, 0, limits.PROCESSES)
        if self.max_time_s is not None:
            checks.number("train.max_time_s", self.max_time_s, strict=True)
        checks.number("train.lr", self.lr, strict=True, maximum=limits.LEARNING_RATE)
        checks.choice("train.logger", self.logger, LOGGERS)
        if not isinstance(self.accelerator, str) or not self.accelerator:
            raise ValueError(
                f"train.accelerator must be a name such as auto, cpu or gpu, "
                f"got {self.accelerator!r}"
            )
        if not (isinstance(self.devices, str) and self.devices) and not (
            isinstance(self.devices, int)
            and not isinstance(self.devices, bool)
            and (self.devices >= 1 or self.devices == -1)
        ):
            raise ValueError(
                "train.devices must be a positive number of devices, -1 (all), or a "
                f"Lightning device string such as auto, got {checks.describe(self.devices)}"
            )
        if isinstance(self.devices, int):
            checks.integer("train.devices", self.devices, -1, limits.DEVICES)
        checks.flag("train.progress", self.progress)
        checks.choice("train.labels", self.labels, TRAINING_LABELS)


def _logger(kind: str, out: Path):
    import lightning as L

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
    return False


@contextlib.contextmanager
def _sigint_kept():
    """Restore the SIGINT handler after Lightning, which ignores SIGINT once it caught one."""
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT) if main else None
    try:
        yield
    finally:
        if main and previous is not None:
            signal.signal(signal.SIGINT, previous)


def _fit(trainer: L.Trainer, module: PredictorModule, data: WindowDataModule) -> None:
    """`trainer.fit`, with Ctrl-C raised as KeyboardInterrupt: Lightning catches it, tears
    down and calls sys.exit(1) (or, in other versions, returns with `interrupted` set)."""
    with _sigint_kept():
        try:
            trainer.fit(module, datamodule=data)
        except SystemExit:
            if trainer.interrupted:
                raise KeyboardInterrupt from None
            raise
    if trainer.interrupted:
        raise KeyboardInterrupt


def train_predictor(
    root: Path,
    out: Path,
    predictor: PredictorConfig,
    fusion: str,
    window: WindowConfig,
    cfg: TrainConfig,
    seed: int,
) -> Path:
    """Train on `root`'s train split; writes `out/model.pt` (+ `model.json`) and
    `out/train.json`. An interrupted training raises KeyboardInterrupt and saves nothing."""
    import lightning as L

    from coopuq.lit.datamodule import WindowDataModule
    from coopuq.lit.module import PredictorModule

    L.seed_everything(seed, workers=True, verbose=False)
    logging.getLogger("lightning.pytorch").setLevel(logging.WARNING)
    warnings.filterwarnings("ignore", message=".*LeafSpec.*")
    warnings.filterwarnings("ignore", message=".*does not have many workers.*")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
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
    _fit(trainer, module, data)
    elapsed = time.perf_counter() - t0
    path = out / CHECKPOINT
    if not trainer.is_global_zero:  # DDP: rank 0 writes the files
        return path
    save_predictor(module.model, path, trained_as=fusion)
    guard_fired = trainer.global_step < cfg.max_steps
    if guard_fired:
        print(
            f"train: warning: the time guard train.max_time_s={cfg.max_time_s:g} stopped "
            f"training after {trainer.global_step} of {cfg.max_steps} steps; this model depends "
            "on the machine's speed, so reruns will not give the same numbers"
        )
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    write_json_atomic(
        out / "train.json",
        checks.json_ready(
            {
                "steps": trainer.global_step,
                "max_steps": cfg.max_steps,
                "stopped_by": "max_time_s" if guard_fired else "max_steps",
                "time_s": elapsed,
                "metrics": metrics,
                "parameters": sum(p.numel() for p in module.model.parameters()),
            }
        ),
        owner="train",
    )
    return path
