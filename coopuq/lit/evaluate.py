"""Evaluating a predictor: Table I metrics per horizon step and condition, bandwidth, FPS.

Conditions: `no_delay`; `delay` (neighbour data `delay` steps old: 2 steps = 200 ms); `noise`
(localisation noise on shared poses). Each condition runs once per evaluation seed (the window
subset, the VAE samples and the noise depend on it); we report mean and std over seeds.
"""

from __future__ import annotations

import dataclasses
import gc
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from coopuq import checks, limits
from coopuq.comm import encode_features, encode_forecast, encode_scan
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.metrics import KEYS, ForecastMeter
from coopuq.models.cooperative import CooperativePredictor

SCORED_LABELS = ("fused_scans", "own_scans", "oracle")


@dataclass(frozen=True)
class EvalConfig:
    windows: int = 2000  # test windows per condition and seed (a seeded random subset)
    batch_size: int = 32
    samples: int = 4  # M VAE samples per forecast
    seeds: tuple[int, ...] = (0,)
    delay: int = 2  # steps: the paper's 200 ms
    pose_noise: float = 0.1  # m
    heading_noise: float = 0.02  # rad
    fps_windows: int = 40  # test windows forecast in each FPS repeat
    fps_repeats: int = 5  # timed repeats: FPS is their median, reported with (min, max)
    fps_warmup: int = 1  # untimed passes over the same windows before timing
    bandwidth_steps: int = 100
    labels: str = "fused_scans"  # what forecasts are scored on (the paper's: the team's scans)
    oracle: bool = True  # also score on true occupancy, where the data has it (simulation)
    dataset: str | None = None  # evaluate on this dataset (e.g. an imported recording)
    split: str = "test"
    persistence: bool = True  # also score the last observed grid held (persistence rows)

    def __post_init__(self):
        checks.tuples_from_lists(self)
        for name in (
            "windows",
            "batch_size",
            "samples",
            "fps_windows",
            "fps_repeats",
            "bandwidth_steps",
        ):
            checks.integer(f"eval.{name}", getattr(self, name), minimum=1, maximum=10**9)
        checks.integer("eval.samples", self.samples, minimum=1, maximum=limits.SAMPLES)
        checks.integer("eval.batch_size", self.batch_size, minimum=1, maximum=65_536)
        checks.integer("eval.fps_warmup", self.fps_warmup, minimum=0, maximum=10**6)
        checks.integer("eval.delay", self.delay, minimum=0, maximum=limits.FRAMES)
        checks.number("eval.pose_noise", self.pose_noise, maximum=limits.LENGTH)
        checks.number("eval.heading_noise", self.heading_noise)
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise ValueError(f"eval.seeds must be a non-empty list of seeds, got {self.seeds!r}")
        for seed in self.seeds:
            checks.integer("eval.seeds", seed, minimum=0, maximum=limits.SEED)
        checks.choice("eval.labels", self.labels, SCORED_LABELS)
        checks.flag("eval.oracle", self.oracle)
        checks.flag("eval.persistence", self.persistence)
        if self.dataset is not None and (not isinstance(self.dataset, str) or not self.dataset):
            raise ValueError(f"eval.dataset must be a dataset directory, got {self.dataset!r}")
        if not isinstance(self.split, str) or not self.split:
            raise ValueError(f"eval.split must be a split name, got {self.split!r}")


def conditions(window: WindowConfig, cfg: EvalConfig) -> dict[str, WindowConfig]:
    base = dataclasses.replace(window, delay=0, max_delay=None, pose_noise=0.0, heading_noise=0.0)
    out = {"no_delay": base}
    if window.fusion != "none":
        out["delay"] = dataclasses.replace(base, delay=cfg.delay)
        out["noise"] = dataclasses.replace(
            base, pose_noise=cfg.pose_noise, heading_noise=cfg.heading_noise
        )
    return out


def _label_keys(window: WindowConfig) -> dict[str, str]:
    """Batch key of each label set scored: the primary labels, then `extra_labels`."""
    return {window.labels: "future", **{m: f"future_{m}" for m in window.extra_labels}}


@torch.inference_mode()
def _run(model, data, cfg: EvalConfig, labels: dict[str, str], seed: int, desc: str) -> dict:
    """{label set: metrics} of one pass over `data` (one forecast per window, scored on every
    label set in `labels`)."""
    torch.manual_seed(seed)
    loader = torch.utils.data.DataLoader(data, batch_size=cfg.batch_size, shuffle=False)
    meters = {name: ForecastMeter() for name in labels}
    for batch in tqdm(loader, desc=desc, unit="batch", leave=False):
        pred = model(batch, samples=cfg.samples)["pred"]
        for name, key in labels.items():
            meters[name].update(pred, batch[key])
    return {name: meter.compute() for name, meter in meters.items()}


def _over_seeds(per_seed: list[dict]) -> dict:
    """{metric: {"mean": [h], "std": [h]}} over the evaluation seeds' results."""
    return {
        m: {
            "mean": np.mean([s[m] for s in per_seed], axis=0).tolist(),
            "std": (
                np.std([s[m] for s in per_seed], axis=0, ddof=1).tolist()
                if len(per_seed) > 1
                else [0.0] * len(per_seed[0][m])
            ),
        }
        for m in KEYS  # ours and the authors' definitions (coopuq.metrics)
    }


def evaluate_metrics(
    model, root: Path, window: WindowConfig, cfg: EvalConfig, split: str = "test"
) -> tuple[dict, dict]:
    """Score `model` on `split`: ({condition: {metric: {"mean": [h], "std": [h]}}} on the
    window's primary labels, {extra label set: the same for the no-delay condition}).

    `model` is anything called as `model(batch, samples=M)["pred"]` → (B, h, S, S) occupancy
    probabilities: a CooperativePredictor or a baseline such as persistence."""
    model.eval()
    labels = _label_keys(window)
    results, extra = {}, {}
    for name, wcfg in conditions(window, cfg).items():
        scored = labels if name == "no_delay" else {window.labels: "future"}
        per_seed = []
        for seed in cfg.seeds:
            ds = WindowDataset(root, split, wcfg if name == "no_delay" else _primary(wcfg), seed)
            pick = np.random.default_rng(seed).permutation(len(ds))[: cfg.windows]
            subset = torch.utils.data.Subset(ds, sorted(pick.tolist()))
            per_seed.append(_run(model, subset, cfg, scored, seed, f"eval {name} seed {seed}"))
        results[name] = _over_seeds([s[window.labels] for s in per_seed])
        if name == "no_delay":
            extra = {m: _over_seeds([s[m] for s in per_seed]) for m in window.extra_labels}
    return results, extra


def _primary(window: WindowConfig) -> WindowConfig:
    """The window without its extra label sets (they are scored without delay only)."""
    return dataclasses.replace(window, extra_labels=())


def fps_summary(rates: list[float]) -> tuple[float, tuple[float, float]]:
    """The median of per-repeat rates (forecasts per second) and their (min, max) spread."""
    if not rates:
        raise ValueError("fps_summary needs at least one timed repeat")
    return float(np.median(rates)), (float(min(rates)), float(max(rates)))


def _synchronize(model: torch.nn.Module) -> None:
    """Wait for queued GPU work, so a timer read after it counts the work (no-op on CPU)."""
    device = next(model.parameters(), torch.empty(0)).device
    if device.type == "cuda":
        torch.cuda.synchronize(device)


@torch.inference_mode()
def measure_fps(
    model: CooperativePredictor, root: Path, window: WindowConfig, cfg: EvalConfig
) -> tuple[float, tuple[float, float]]:
    """Forecasts per second for one window at a time, preprocessing (window building) and
    fusion included; all robots' forecasts of a cooperative forecast are computed here, so
    this is the cost of the whole cooperative forecast.

    The same `fps_windows` test windows are forecast `fps_warmup` times untimed (numba's
    first compilation, the episode cache, allocator growth), then `fps_repeats` times timed
    with the garbage collector paused, on the torch thread count the caller fixed (the
    prediction job sets `threads`). Returns the median rate over repeats and the (min, max)
    of the repeats: a busy machine shows as a wide spread, not as a different median.
    """
    model.eval()
    ds = WindowDataset(root, cfg.split, dataclasses.replace(window, delay=0, max_delay=None))
    picks = np.random.default_rng(0).permutation(len(ds))[: cfg.fps_windows].tolist()

    def forecast_all() -> None:
        for k in picks:
            model({key: v[None] for key, v in ds[k].items()}, samples=cfg.samples)
        _synchronize(model)

    for _ in range(cfg.fps_warmup):
        forecast_all()
    threads = torch.get_num_threads()
    rates = []
    collecting = gc.isenabled()
    gc.disable()
    try:
        for _ in range(cfg.fps_repeats):
            t0 = time.perf_counter()
            forecast_all()
            rates.append(len(picks) / (time.perf_counter() - t0))
    finally:
        if collecting:
            gc.enable()
    if torch.get_num_threads() != threads:
        raise RuntimeError(f"torch's thread count changed while timing ({threads} before)")
    return fps_summary(rates)


@torch.inference_mode()
def measure_bandwidth(
    model: CooperativePredictor,
    root: Path,
    window: WindowConfig,
    aggregate: str,
    cfg: EvalConfig,
    rate_hz: float = 10.0,
) -> float | None:
    """MB/s one robot sends at 10 Hz, from encoding its real messages over consecutive steps."""
    fusion = window.fusion
    if fusion == "none":
        return None
    ds = WindowDataset(root, cfg.split, dataclasses.replace(window, delay=0, max_delay=None))
    rows = np.flatnonzero((ds.items[:, 0] == 0) & (ds.items[:, 1] == 0) & (ds.items[:, 2] == 0))
    rows = rows[: cfg.bandwidth_steps]
    ep = ds._episode(0, 0)[0]  # the dataset's own cached copy of the split's first episode
    total = 0
    for k in rows:
        t = int(ds.items[k, 3])
        pose = ep.poses[t, 0]
        if fusion == "early":
            total += len(encode_scan(ep.scans[t, 0], pose, 0, t, float(ep.timestamps[t])))
        sends_forecast = fusion == "late" or aggregate == "uncertainty"
        if sends_forecast or fusion == "middle":
            batch = {key: v[None] for key, v in ds[int(k)].items()}
            msg = model.messages(batch, samples=cfg.samples)
            if sends_forecast:
                unc = msg.get("uncertainty") if aggregate == "uncertainty" else None
                total += len(
                    encode_forecast(
                        msg["forecast"][0],
                        pose,
                        0,
                        t,
                        float(t) / rate_hz,
                        uncertainty=None if unc is None else unc[0],
                    )
                )
            if fusion == "middle":
                features = torch.cat([msg["hidden"][0], msg["cell"][0]])
                total += len(encode_features(features, pose, 0, t, float(t) / rate_hz))
    return total / max(len(rows), 1) * rate_hz / 1e6
