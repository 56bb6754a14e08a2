"""The LightningModule around `CooperativePredictor`, and checkpoint loading that refuses a
checkpoint whose config does not match."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import lightning as L
import torch

from coopuq.metrics import ForecastMeter
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig


class NonFiniteLossError(ValueError):
    """Training produced a NaN or infinite loss (reported as a one-line error)."""


class CheckpointMismatchError(ValueError):
    """A checkpoint trained with another config than the one asked for."""


class PredictorModule(L.LightningModule):
    """Trains and validates one predictor. Hyper-parameters are plain data (saved in the ckpt)."""

    def __init__(
        self,
        predictor: dict,
        fusion: str,
        aggregate: str = "none",
        lr: float = 1e-3,
        samples: int = 1,
    ):
        super().__init__()
        self.save_hyperparameters()
        self.model = CooperativePredictor(PredictorConfig(**predictor), fusion, aggregate)
        self.val_meter = ForecastMeter()

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        out = self.model(batch, samples=1)
        loss = out["loss"]
        if not torch.isfinite(loss):
            raise NonFiniteLossError(
                f"training loss became {loss.item()} at step {self.global_step} "
                f"(lr {self.hparams.lr}); lower the learning rate or check the data"
            )
        self.log_dict(
            {"train/loss": loss, "train/bce": out["bce"], "train/kl": out["kl"]},
            prog_bar=True,
            on_step=True,
            on_epoch=False,
            batch_size=len(batch["past"]),
        )
        return loss

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        out = self.model(batch, samples=self.hparams.samples)
        self.val_meter.update(out["pred"], batch["future"])

    def on_validation_epoch_end(self) -> None:
        if self.val_meter.count == 0:
            return
        m = self.val_meter.compute()
        self.log_dict(
            {
                "val/ssim_1": m["ssim"][0],
                "val/ssim_h": m["ssim"][-1],
                "val/iou_1": m["iou"][0],
                "val/wmse_1": m["wmse"][0],
            },
            prog_bar=True,
        )
        self.val_meter.reset()

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.hparams.lr)


def _differences(saved: dict, wanted: dict, prefix: str = "") -> list[str]:
    out = []
    for key in sorted(set(saved) | set(wanted)):
        a, b = saved.get(key, "<missing>"), wanted.get(key, "<missing>")
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{key}.")
        elif a != b and not (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b)):
            out.append(f"{prefix}{key}: checkpoint {a!r}, config {b!r}")
    return out


def load_predictor(path: Path, predictor: PredictorConfig, fusion: str) -> PredictorModule:
    """Load a checkpoint, refusing one trained with another predictor config or fusion mode."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    saved = ckpt.get("hyper_parameters", {})
    wanted = {"predictor": dataclasses.asdict(predictor), "fusion": fusion}
    diff = _differences({k: saved.get(k) for k in wanted}, wanted)
    if diff:
        raise CheckpointMismatchError(
            f"{path}: checkpoint does not match the config: " + "; ".join(diff)
        )
    module = PredictorModule(**saved)
    module.load_state_dict(ckpt["state_dict"])
    return module.eval()
