"""Dataset build and loading throughput, and bytes on disk per window.

    python benchmarks/bench_data.py [--episodes 4] [--steps 400] [--labels fused_scans,oracle]

Prints: build throughput per core (environment steps/s and windows/s), bytes on disk per
window, and single-process loader windows/s for each fusion mode and label mode (the target
is >= 2,000 early-fusion windows/s per core).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from _common import pin_to_one_core  # noqa: E402

from coopuq.data.build import DatasetConfig, build_dataset  # noqa: E402
from coopuq.data.collect import CollectConfig  # noqa: E402
from coopuq.data.windows import WindowConfig, WindowDataset  # noqa: E402
from coopuq.sim.scenarios import load_scenario  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--windows", type=int, default=3000)
    parser.add_argument("--labels", default="fused_scans", help="label modes, comma-separated")
    args = parser.parse_args()
    pin_to_one_core()
    env = load_scenario("train", num_pedestrians=[10, 15], max_steps=10**9)
    cfg = DatasetConfig(
        env=env,
        collect=CollectConfig(),
        episodes={"train": args.episodes},
        steps=args.steps,
        episodes_per_shard=args.episodes,
        seed=0,
    )
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "bench"
        # warm the JIT caches with a one-episode build elsewhere
        warm = DatasetConfig(**{**cfg.__dict__, "episodes": {"train": 1}, "steps": 20})
        build_dataset(warm, Path(tmp) / "warm", workers=1, progress=False)
        t0 = time.perf_counter()
        index = build_dataset(cfg, root, workers=1, progress=False)
        build_s = time.perf_counter() - t0
        steps = args.episodes * args.steps
        samples = index["splits"]["train"]["samples"]
        size = sum(s["bytes"] for s in index["shards"])
        print(
            f"build, one core: {args.episodes} episodes x {args.steps} steps, 3 robots, "
            f"10-15 pedestrians"
        )
        print(
            f"  {steps / build_s:8.0f} env steps/s   {samples / build_s:8.0f} windows/s   "
            f"{size / samples:6.0f} B on disk per window ({size / 2**20:.1f} MiB)"
        )
        print("loader, one process (windows/s, random access, after one pass of warm-up):")
        for labels, fusion in itertools.product(args.labels.split(","), ("none", "early", "late")):
            ds = WindowDataset(root, "train", WindowConfig(fusion=fusion, delay=2, labels=labels))
            rng = np.random.default_rng(0)
            order = rng.permutation(len(ds))[: args.windows]
            for k in order[:200]:
                ds[int(k)]
            for reader in ds.readers:  # count episode loading too: empty the cache
                reader.close()
            ds._cache.clear()
            t0 = time.perf_counter()
            for k in order:
                ds[int(k)]
            dt = time.perf_counter() - t0
            print(
                f"  {fusion:6s} labels {labels:12s} {len(order) / dt:8.0f} windows/s "
                f"({1e6 * dt / len(order):.0f} µs/window)"
            )


if __name__ == "__main__":
    main()
