"""job=forecast's throughput for one robot on one core, beside the 10 Hz a live robot needs.

    python benchmarks/bench_forecast.py [--recording BAG] [--widths demo paper] [--samples 1 4]

The recording (default: the Hokuyo fixture, ../shared/fixtures/real/hokuyo_indoor_ros1.bag)
is imported in memory as job=forecast does (scan matching; its time is reported, not counted).
The process is pinned to one CPU and torch runs one thread. For each predictor width (weights
untrained: the cost does not depend on them) and number of VAE samples M it reports, over every
window of the recording's one robot, in windows per second:

- live: what a robot does each step: its window's input grids (`window_inputs`) and one
  forecast with its uncertainty (the model, batch 1, torch.inference_mode);
- offline: job=forecast's whole loop (`forecast_steps`: also the observed future grids and
  SSIM/IoU) and writing the MCAP (`write_forecast_mcap`, zstd chunks) to a temporary file;
- and the two parts of live alone: the input grids, and the model on ready batches.

A live robot needs 10 windows/s (one per 0.1 s tick).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from _common import pin_to_one_core  # noqa: E402

from coopuq.data.forecast_mcap import write_forecast_mcap  # noqa: E402
from coopuq.data.importer import ImportOptions, recording_episodes  # noqa: E402
from coopuq.jobs.forecast import forecast_steps, ready_robots  # noqa: E402
from coopuq.models.cooperative import CooperativePredictor  # noqa: E402
from coopuq.models.sogmp import PredictorConfig  # noqa: E402
from coopuq.perception.config import WindowConfig  # noqa: E402
from coopuq.perception.grids import Lidar  # noqa: E402
from coopuq.perception.windows import window_inputs  # noqa: E402

FIXTURE = Path(__file__).resolve().parents[2] / "shared/fixtures/real/hokuyo_indoor_ros1.bag"
LIVE_HZ = 10.0


def _rate(count: int, seconds: float) -> str:
    return f"{count / seconds:8.1f} windows/s ({1e3 * seconds / count:6.2f} ms each)"


def _live(model, ep, lidar, window, samples, ts) -> tuple[float, float, float]:
    """Seconds for (inputs + model, inputs only, model only) over the windows at steps ts."""
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    items = [window_inputs(ep, lidar, window, 0, t, rng) for t in ts]
    inputs = time.perf_counter() - start
    batches = [{k: torch.from_numpy(v[None]) for k, v in it.items()} for it in items]
    with torch.inference_mode():
        model(batches[0], samples=samples)  # warm-up
        start = time.perf_counter()
        for b in batches:
            model(b, samples=samples)
        forward = time.perf_counter() - start
    return inputs + forward, inputs, forward


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--recording", type=Path, default=FIXTURE)
    p.add_argument("--widths", nargs="+", default=["demo", "paper"], choices=["demo", "paper"])
    p.add_argument("--samples", nargs="+", type=int, default=[1, 4])
    args = p.parse_args()
    if not args.recording.exists():
        sys.exit(f"bench_forecast: {args.recording}: no such recording (pass --recording)")
    print(pin_to_one_core(), "; torch threads 1")
    torch.set_num_threads(1)
    start = time.perf_counter()
    rec = recording_episodes(args.recording, ImportOptions())
    ep, layout = rec.episodes[0], rec.layout
    print(
        f"{args.recording.name}: {ep.num_steps} steps of 1 robot, imported in "
        f"{time.perf_counter() - start:.1f} s (scan matching, not counted below)"
    )
    window = WindowConfig(fusion="none")
    lidar = Lidar.from_angles(layout.angles, layout.max_range)
    ready, _ = ready_robots(ep, window.past, window.future, ())
    ts = [t for t, robots in enumerate(ready) if robots]
    print(f"{len(ts)} windows; a live robot needs {LIVE_HZ:g} windows/s\n")
    for widths in args.widths:
        torch.manual_seed(0)
        model = CooperativePredictor(getattr(PredictorConfig, widths)(), "none").eval()
        for m in args.samples:
            live, inputs, forward = _live(model, ep, lidar, window, m, ts)
            with tempfile.TemporaryDirectory() as tmp:
                start = time.perf_counter()
                steps = forecast_steps(model, ep, lidar, window, m, 0)
                write_forecast_mcap(ep, layout, Path(tmp) / "f.mcap", steps, horizon=5)
                offline = time.perf_counter() - start
                size = (Path(tmp) / "f.mcap").stat().st_size / 2**20
            print(f"{widths} widths, M = {m}:")
            print(f"  live    (inputs + forecast)   {_rate(len(ts), live)}")
            print(f"    input grids                 {_rate(len(ts), inputs)}")
            print(f"    forecast (model)            {_rate(len(ts), forward)}")
            print(f"  offline (job=forecast, MCAP)  {_rate(len(ts), offline)}  {size:.0f} MiB")


if __name__ == "__main__":
    main()
