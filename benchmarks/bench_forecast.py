"""job=forecast's throughput for one robot on one core, beside the 10 Hz a live robot needs.

    python benchmarks/bench_forecast.py [--recording BAG] [--widths demo paper] [--samples 1 4]
                                        [--windows N] [--static]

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

A live robot needs 10 windows/s (one per 0.1 s tick). Each rate is given in CPU time of this
process (what one core does, also on a machine that other jobs share) and in wall time (the
same on an idle machine). `--windows N` times the first N windows only; `--static` imports
without scan matching (the windows cost the same whatever the poses).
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


class Clock:
    """Wall and CPU seconds since it started (or since `restart`)."""

    def __init__(self) -> None:
        self.restart()

    def restart(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def read(self) -> tuple[float, float]:
        return time.perf_counter() - self.wall, time.process_time() - self.cpu


def _rate(count: int, seconds: tuple[float, float]) -> str:
    wall, cpu = seconds
    return (
        f"{count / cpu:8.1f} windows/s of CPU ({1e3 * cpu / count:6.2f} ms each; "
        f"wall {count / wall:.1f}/s)"
    )


def _live(model, ep, lidar, window, samples, ts) -> tuple[tuple, tuple, tuple]:
    """(wall, CPU) seconds for (inputs + model, inputs only, model only) over steps ts."""
    rng = np.random.default_rng(0)
    window_inputs(ep, lidar, window, 0, ts[0], rng)  # warm-up: numba loads its kernels
    clock = Clock()
    items = [window_inputs(ep, lidar, window, 0, t, rng) for t in ts]
    inputs = clock.read()
    batches = [{k: torch.from_numpy(v[None]) for k, v in it.items()} for it in items]
    with torch.inference_mode():
        model(batches[0], samples=samples)  # warm-up
        clock.restart()
        for b in batches:
            model(b, samples=samples)
        forward = clock.read()
    return (inputs[0] + forward[0], inputs[1] + forward[1]), inputs, forward


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--recording", type=Path, default=FIXTURE)
    p.add_argument("--widths", nargs="+", default=["demo", "paper"], choices=["demo", "paper"])
    p.add_argument("--samples", nargs="+", type=int, default=[1, 4])
    p.add_argument("--windows", type=int, default=None, help="time the first N windows only")
    p.add_argument("--static", action="store_true", help="import without scan matching")
    args = p.parse_args()
    if not args.recording.exists():
        sys.exit(f"bench_forecast: {args.recording}: no such recording (pass --recording)")
    print(pin_to_one_core(), "; torch threads 1")
    torch.set_num_threads(1)
    start = time.perf_counter()
    rec = recording_episodes(args.recording, ImportOptions(static=args.static))
    ep, layout = rec.episodes[0], rec.layout
    print(
        f"{args.recording.name}: {ep.num_steps} steps of 1 robot, imported in "
        f"{time.perf_counter() - start:.1f} s ({'fixed sensor' if args.static else 'scan matching'}"
        ", not counted below)"
    )
    window = WindowConfig(fusion="none")
    lidar = Lidar.from_angles(layout.angles, layout.max_range)
    ready, _ = ready_robots(ep, window.past, window.future, ())
    ts = [t for t, robots in enumerate(ready) if robots][: args.windows]
    if args.windows is not None:  # job=forecast's loop over the episode cut after those windows
        ep = _first_steps(ep, ts[-1] + window.future + 1)
    print(f"{len(ts)} windows; a live robot needs {LIVE_HZ:g} windows/s\n")
    for widths in args.widths:
        torch.manual_seed(0)
        model = CooperativePredictor(getattr(PredictorConfig, widths)(), "none").eval()
        for m in args.samples:
            live, inputs, forward = _live(model, ep, lidar, window, m, ts)
            with tempfile.TemporaryDirectory() as tmp:
                clock = Clock()
                steps = forecast_steps(model, ep, lidar, window, m, 0)
                write_forecast_mcap(ep, layout, Path(tmp) / "f.mcap", steps, horizon=5)
                offline = clock.read()
                size = (Path(tmp) / "f.mcap").stat().st_size / 2**20
            print(f"{widths} widths, M = {m}:")
            print(f"  live    (inputs + forecast)   {_rate(len(ts), live)}")
            print(f"    input grids                 {_rate(len(ts), inputs)}")
            print(f"    forecast (model)            {_rate(len(ts), forward)}")
            print(f"  offline (job=forecast, MCAP)  {_rate(len(ts), offline)}  {size:.0f} MiB")


def _first_steps(ep, steps: int):
    """The episode's first `steps` steps."""
    import dataclasses

    cut = {k: getattr(ep, k)[:steps] for k in ("scans", "poses", "velocities", "active")}
    return dataclasses.replace(ep, timestamps=ep.timestamps[:steps], **cut)


if __name__ == "__main__":
    main()
