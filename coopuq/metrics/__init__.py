"""Evaluation metrics (§V-B): forecast metrics (Table I) and navigation metrics (Table II)."""

from coopuq.metrics.forecast import (
    ForecastMeter,
    forecast_metrics,
    iou,
    per_map_iou,
    per_map_ssim,
    per_map_wmse,
    ssim,
    wmse,
)
from coopuq.metrics.navigation import robot_outcomes, summarize

__all__ = [
    "ForecastMeter",
    "forecast_metrics",
    "iou",
    "per_map_iou",
    "per_map_ssim",
    "per_map_wmse",
    "robot_outcomes",
    "ssim",
    "summarize",
    "wmse",
]
