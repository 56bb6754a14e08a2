"""The LightningModule around `CooperativePredictor` (checkpoints: `coopuq.models.checkpoint`)."""

from __future__ import annotations

import lightning as L
import torch

from coopuq.metrics import ForecastMeter
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig


class NonFiniteLossError(ValueError):
    """Training produced a NaN or infinite loss (reported as a one-line error)."""


class PredictorModule(L.LightningModule):
    """Trains and validates one predictor. Hyper-parameters are plain data."""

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
