"""Evaluation metrics (§V-B): forecast metrics (Table I) and navigation metrics (Table II).

`forecast`: the per-map definitions, ours and the authors'; `meter`: per horizon step over a
test set, as Table I reports them; `navigation`: per robot and over episodes.
"""

from coopuq.metrics.forecast import (
    global_ssim,
    iou,
    iou_authors,
    per_batch_global_ssim,
    per_batch_wmse_median_frequency,
    per_map_global_ssim,
    per_map_iou,
    per_map_iou_authors,
    per_map_ssim,
    per_map_wmse,
    ssim,
    wmse,
    wmse_median_frequency,
)
from coopuq.metrics.meter import AUTHORS_BATCH, KEYS, ForecastMeter, forecast_metrics
from coopuq.metrics.navigation import robot_outcomes, summarize

__all__ = [
    "AUTHORS_BATCH",
    "KEYS",
    "ForecastMeter",
    "forecast_metrics",
    "global_ssim",
    "iou",
    "iou_authors",
    "per_batch_global_ssim",
    "per_batch_wmse_median_frequency",
    "per_map_global_ssim",
    "per_map_iou",
    "per_map_iou_authors",
    "per_map_ssim",
    "per_map_wmse",
    "robot_outcomes",
    "ssim",
    "summarize",
    "wmse",
    "wmse_median_frequency",
]
