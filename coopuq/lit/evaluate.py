"""Evaluating a predictor: Table I metrics per horizon step and condition, bandwidth, FPS.

Conditions: `no_delay`; `delay` (neighbour data `delay` steps old: 2 steps = 200 ms); `noise`
(localisation noise on shared poses). Each condition runs once per evaluation seed (the window
subset, the VAE samples and the noise depend on it); we report mean and std over seeds.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from coopuq import checks
from coopuq.comm import encode_features, encode_forecast, encode_scan
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.metrics import KEYS, ForecastMeter
from coopuq.models.cooperative import CooperativePredictor


@dataclass(frozen=True)
class EvalConfig:
    windows: int = 2000  # test windows per condition and seed (a seeded random subset)
    batch_size: int = 32
    samples: int = 4  # M VAE samples per forecast
    seeds: tuple[int, ...] = (0,)
    delay: int = 2  # steps: the paper's 200 ms
    pose_noise: float = 0.1  # m
    heading_noise: float = 0.02  # rad
    fps_windows: int = 40
    fps_repeats: int = 3
    bandwidth_steps: int = 100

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
            checks.integer(f"eval.{name}", getattr(self, name), minimum=1)
        checks.integer("eval.delay", self.delay, minimum=0)
        for name in ("pose_noise", "heading_noise"):
            checks.number(f"eval.{name}", getattr(self, name))
        if not isinstance(self.seeds, tuple) or not self.seeds:
            raise ValueError(f"eval.seeds must be a non-empty list of seeds, got {self.seeds!r}")
        for seed in self.seeds:
            checks.integer("eval.seeds", seed, minimum=0)


def conditions(window: WindowConfig, cfg: EvalConfig) -> dict[str, WindowConfig]:
    base = dataclasses.replace(window, delay=0, max_delay=None, pose_noise=0.0, heading_noise=0.0)
    out = {"no_delay": base}
    if window.fusion != "none":
        out["delay"] = dataclasses.replace(base, delay=cfg.delay)
        out["noise"] = dataclasses.replace(
            base, pose_noise=cfg.pose_noise, heading_noise=cfg.heading_noise
        )
    return out


@torch.inference_mode()
def _run(model: CooperativePredictor, data, cfg: EvalConfig, seed: int, desc: str) -> dict:
    torch.manual_seed(seed)
    loader = torch.utils.data.DataLoader(data, batch_size=cfg.batch_size, shuffle=False)
    meter = ForecastMeter()
    for batch in tqdm(loader, desc=desc, unit="batch", leave=False):
        meter.update(model(batch, samples=cfg.samples)["pred"], batch["future"])
    return meter.compute()


def evaluate_metrics(
    model: CooperativePredictor, root: Path, window: WindowConfig, cfg: EvalConfig
) -> dict:
    """{condition: {metric: {"mean": [h], "std": [h]}}} over the evaluation seeds."""
    model.eval()
    results = {}
    for name, wcfg in conditions(window, cfg).items():
        per_seed = []
        for seed in cfg.seeds:
            ds = WindowDataset(root, "test", wcfg, seed=seed)
            pick = np.random.default_rng(seed).permutation(len(ds))[: cfg.windows]
            subset = torch.utils.data.Subset(ds, sorted(pick.tolist()))
            per_seed.append(_run(model, subset, cfg, seed, f"eval {name} seed {seed}"))
        results[name] = {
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
    return results


@torch.inference_mode()
def measure_fps(
    model: CooperativePredictor, root: Path, window: WindowConfig, cfg: EvalConfig
) -> tuple[float, float]:
    """Forecasts per second for one window at a time, preprocessing (window building) and
    fusion included; all robots' forecasts of a cooperative forecast are computed here, so
    this is the cost of the whole cooperative forecast. Mean and std over repeats."""
    model.eval()
    ds = WindowDataset(root, "test", dataclasses.replace(window, delay=0, max_delay=None))
    picks = np.random.default_rng(0).permutation(len(ds))[: cfg.fps_windows].tolist()
    for k in picks[:3]:  # warm-up
        model({key: v[None] for key, v in ds[k].items()}, samples=cfg.samples)
    rates = []
    for _ in range(cfg.fps_repeats):
        t0 = time.perf_counter()
        for k in picks:
            item = ds[k]
            model({key: v[None] for key, v in item.items()}, samples=cfg.samples)
        rates.append(len(picks) / (time.perf_counter() - t0))
    return float(np.mean(rates)), float(np.std(rates, ddof=1) if len(rates) > 1 else 0.0)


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
    ds = WindowDataset(root, "test", dataclasses.replace(window, delay=0, max_delay=None))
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
