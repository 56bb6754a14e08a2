"""Environment steps per second on one core, and memory over a long run.

The setting measured: the `test` scenario with 3 robots, 10 pedestrians and 720 beams per scan,
random actions. Episodes that end are reset, and resets are counted in the time (they build a
crowd and plan ten paths), so the figure is what a rollout loop sees. For scale, the last line
recalls the rates of two other crowd-navigation simulators, recorded when this one was specified
(not measured by this script): CrowdNav with 1 robot, 10 humans and no LiDAR, and IR-SIM with
3 LiDAR robots. Run:

    python benchmarks/bench_env.py [--steps 10000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from _common import pin_to_one_core  # noqa: E402

from coopuq.sim import parallel_env  # noqa: E402


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run(steps: int, seed: int = 0) -> dict:
    env = parallel_env("test", num_pedestrians=[10, 10], num_beams=720)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(3000):  # warm-up: JIT, the visibility-graph cache of the three layouts
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    resets, step_time, reset_time, memory = 0, 0.0, 0.0, []
    for k in range(steps):
        if not env.agents:
            t0 = time.perf_counter()
            env.reset()
            reset_time += time.perf_counter() - t0
            resets += 1
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        t0 = time.perf_counter()
        env.step(actions)
        step_time += time.perf_counter() - t0
        if k % (steps // 10) == 0:
            memory.append(rss_mib())
    memory.append(rss_mib())
    return {
        "steps": steps,
        "resets": resets,
        "step_time": step_time,
        "reset_time": reset_time,
        "memory": memory,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    args = parser.parse_args()
    pin_to_one_core()
    r = run(args.steps)
    total = r["step_time"] + r["reset_time"]
    print("test scenario, 3 robots, 10 pedestrians, 720 beams, random actions, one core")
    print(f"  steps                         {r['steps']:>10d}  ({r['resets']} resets)")
    print(
        f"  step() only                   {r['steps'] / r['step_time']:>10.0f} steps/s  "
        f"({1e6 * r['step_time'] / r['steps']:.0f} µs/step)"
    )
    print(
        f"  including resets              {r['steps'] / total:>10.0f} steps/s  "
        f"({1e3 * r['reset_time'] / max(r['resets'], 1):.1f} ms/reset)"
    )
    mem = r["memory"]
    print(f"  RSS MiB over the run          {' '.join(f'{m:.1f}' for m in mem)}")
    print(f"  RSS growth over the run       {mem[-1] - mem[0]:+.1f} MiB")
    print(
        "  other simulators, for scale (recorded when this one was specified, not measured "
        "here): CrowdNav 1,154 steps/s (1 robot, 10 humans, no LiDAR); "
        "IR-SIM 16 steps/s (3 LiDAR robots)"
    )


if __name__ == "__main__":
    main()
