"""job=forecast: the predictor's forecasts of a recording or a dataset episode, as MCAP.

`coopuq job=forecast forecast.input=<recording or dataset dir> [forecast.out=<file.mcap>]`
takes the cached predictor of the chosen `fusion` and scale (`job=predict`'s, trained if
missing; or `forecast.checkpoint`, refused with the differences if its config does not match),
runs it over every window of one episode (an imported recording, read through the importer in
memory, or a dataset's episode) and writes the episode's scans and poses with each robot's
forecast, uncertainty, observed future and scores (coopuq.data.forecast_mcap), for Foxglove
(the layout: docs/foxglove/forecast_layout.json).

It is a `coopuq` job rather than a `coopuq-dataset` verb because it needs the predictor: the
same fusion, scale, predictor, training and cache options as job=predict, resolved by Hydra,
while `coopuq-dataset` stays free of the model stack.

Windows are those a live robot has: every step t at which the robot was active over its τ past
frames, with no delay and no localisation noise; the observed future and the scores come where
the recording has the robot's h next steps too. All robots' windows of step t are forecast as
one batch, with torch seeded by `step_seed(seed, t)`, so the same config and seed give the same
bytes.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from coopuq import checks, limits
from coopuq.data.forecast_mcap import WindowForecast, write_forecast_mcap
from coopuq.io import write_json_atomic
from coopuq.jobs import forecast_inputs
from coopuq.jobs.predict import AGGREGATES, TRAINED_AS, prepare, window_config
from coopuq.metrics.forecast import per_map_global_ssim, per_map_iou_authors
from coopuq.models.checkpoint import load_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.perception.grids import Lidar
from coopuq.perception.labels import window_labels
from coopuq.perception.windows import complete_windows, window_inputs

if TYPE_CHECKING:
    from coopuq.data.schema import EpisodeData
    from coopuq.jobs.config import RunConfig

# the forecast each mode shows: its fused one where it fuses forecasts
SHOWN_AGGREGATE = {"none": "none", "early": "uncertainty", "late": "uncertainty", "middle": "none"}


@dataclass(frozen=True)
class ForecastConfig:
    """job=forecast's own options (node `forecast`)."""

    input: str | None = None  # a recording (ROS 1/2 bag, MCAP) or a dataset directory
    out: str | None = None  # the .mcap to write (default: <out_dir>/forecast.mcap)
    episode: int = 0  # which episode of the dataset split, or of the recording's stretches
    split: str = "test"  # a dataset's split
    topics: tuple[str, ...] = ()  # recording: LaserScan topics (several: one robot each)
    frame: str | None = None  # recording: the robots' common TF frame (several robots)
    odom: str | None = None  # recording: nav_msgs/Odometry topic for the poses
    static: bool = False  # recording: a fixed sensor
    aggregate: str | None = None  # default: the mode's fused forecast (SHOWN_AGGREGATE)
    checkpoint: str | None = None  # a predictor model.pt to use instead of the cached one
    robots: tuple[int, ...] = field(default=())  # forecast these robots only (default: all)

    def __post_init__(self):
        checks.tuples_from_lists(self)
        checks.integer("forecast.episode", self.episode, minimum=0, maximum=limits.EPISODES)
        checks.flag("forecast.static", self.static)
        for name in ("input", "out", "frame", "odom", "checkpoint", "aggregate"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValueError(f"forecast.{name} must be a non-empty string, got {value!r}")
        if self.out is not None and not self.out.endswith(".mcap"):
            raise ValueError(f"forecast.out must name a .mcap file, got {self.out!r}")
        for robot in self.robots:
            checks.integer("forecast.robots", robot, minimum=0)


def step_seed(seed: int, t: int) -> int:
    """torch's seed for the forecasts of step t (one batch per step)."""
    return int(np.random.SeedSequence([seed, t]).generate_state(1)[0])


def _aggregate(cfg: RunConfig) -> str:
    mode = cfg.fusion.mode
    aggregate = cfg.forecast.aggregate or SHOWN_AGGREGATE[mode]
    if aggregate not in AGGREGATES[mode]:
        raise ValueError(
            f"forecast.aggregate={aggregate!r}: fusion={mode} forecasts with "
            f"{list(AGGREGATES[mode])}"
        )
    return aggregate


def load_model(cfg: RunConfig, aggregate: str) -> tuple[CooperativePredictor, Path]:
    """The trained predictor of cfg's fusion as a CooperativePredictor with `aggregate`."""
    mode = cfg.fusion.mode
    if cfg.forecast.checkpoint is not None:
        ckpt = Path(cfg.forecast.checkpoint)
    else:
        _, ckpt, _ = prepare(cfg)
    trained = load_predictor(ckpt, cfg.predictor, TRAINED_AS[mode])
    model = CooperativePredictor(cfg.predictor, mode, aggregate)
    model.load_state_dict(trained.state_dict())
    return model.eval(), ckpt


def _collate(items: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.stack([it[k] for it in items])) for k in items[0]}


def ready_robots(ep: EpisodeData, past: int, future: int, robots) -> tuple[list, np.ndarray]:
    """Per step t, the robots with a complete past there; (T, N) bool: and a complete future."""
    t_len, n = ep.active.shape
    chosen = np.zeros(n, bool)
    chosen[list(robots) if robots else slice(None)] = True
    has_past = np.zeros((t_len, n), bool)
    has_past[past - 1 :] = complete_windows(ep.active, past) & chosen
    has_future = np.zeros((t_len, n), bool)
    full = complete_windows(ep.active, past + future)
    has_future[past - 1 : past - 1 + len(full)] = full & chosen
    return [np.flatnonzero(row).tolist() for row in has_past], has_future


@torch.inference_mode()
def forecast_steps(model, ep, lidar, window, samples: int, seed: int, robots=()):
    """Yield, for t = 0 … T−1, the list of WindowForecasts of step t (see the module doc)."""
    ready, observed = ready_robots(ep, window.past, window.future, robots)
    rng = np.random.default_rng(seed)  # unused without delay and noise; window_inputs needs one
    for t, robots_t in enumerate(ready):
        if not robots_t:
            yield []
            continue
        batch = _collate([window_inputs(ep, lidar, window, i, t, rng) for i in robots_t])
        torch.manual_seed(step_seed(seed, t))
        out = model(batch, samples=samples)
        pred, unc = out["pred"].numpy(), out["uncertainty"].numpy()
        step = []
        for row, i in enumerate(robots_t):
            w = WindowForecast(i, pred[row], unc[row])
            if observed[t, i]:
                w.observed = window_labels(ep, lidar, window, i, t, window.labels)
                w.ssim = per_map_global_ssim(pred[row], w.observed).numpy()
                w.iou = per_map_iou_authors(pred[row], w.observed).numpy()
            step.append(w)
        yield step


def run(cfg: RunConfig) -> dict:
    fc = cfg.forecast
    if fc.input is None:
        raise ValueError("forecast.input must name a recording or a dataset directory")
    torch.set_num_threads(cfg.threads)
    t0 = time.perf_counter()
    out_dir = Path(cfg.out_dir)
    mcap = forecast_inputs.check_out(Path(fc.out) if fc.out else out_dir / "forecast.mcap")
    aggregate = _aggregate(cfg)
    if cfg.window.size != cfg.predictor.size:
        raise ValueError(
            f"window.size {cfg.window.size} and predictor.size {cfg.predictor.size} differ: "
            "the predictor forecasts grids of its own size"
        )
    ep, layout, source = forecast_inputs.load_episode(fc, cfg.dataset.past, cfg.dataset.future)
    model, ckpt = load_model(cfg, aggregate)
    window = dataclasses.replace(
        window_config(cfg, cfg.fusion.mode, aggregate, "fused_scans"),
        delay=0,
        max_delay=None,
        pose_noise=0.0,
        heading_noise=0.0,
    )
    lidar = Lidar.from_angles(layout.angles, layout.max_range)
    counter = _Counter(
        forecast_steps(model, ep, lidar, window, cfg.eval.samples, cfg.seed, fc.robots)
    )
    meta = {
        "source": source,
        "fusion": cfg.fusion.mode,
        "aggregate": aggregate,
        "checkpoint": str(ckpt),
        "samples": cfg.eval.samples,
        "seed": cfg.seed,
        "grid": {"size": window.size, "resolution": window.resolution},
    }
    mcap.parent.mkdir(parents=True, exist_ok=True)
    write_forecast_mcap(
        ep,
        layout,
        mcap,
        counter,
        horizon=window.future,
        resolution=window.resolution,
        metadata=meta,
    )
    rate = counter.windows / counter.seconds if counter.seconds > 0 else None
    metrics = {
        "job": "forecast",
        **meta,
        "out": str(mcap),
        "steps": ep.num_steps,
        "robots": ep.num_robots,
        "windows": counter.windows,
        "observed_windows": counter.observed,
        "windows_per_s": rate,
        "threads": cfg.threads,
        "elapsed_s": time.perf_counter() - t0,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out_dir / "metrics.json", checks.json_ready(metrics), owner="forecast")
    shown = f"{rate:.1f} windows/s on {cfg.threads} thread(s)" if rate else "no windows"
    print(f"forecast {counter.windows} windows ({counter.observed} observed), {shown}")
    print(f"wrote    {mcap}")
    return metrics


class _Counter:
    """Passes the forecast steps on, counting windows and the seconds spent making them."""

    def __init__(self, steps):
        self._steps, self.windows, self.observed, self.seconds = steps, 0, 0, 0.0

    def __iter__(self):
        while True:
            start = time.perf_counter()
            try:
                step = next(self._steps)
            except StopIteration:
                return
            self.seconds += time.perf_counter() - start
            self.windows += len(step)
            self.observed += sum(w.observed is not None for w in step)
            yield step
