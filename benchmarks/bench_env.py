"""Environment steps per second on one core, and memory over a long run.

The setting measured: the `test` scenario with 3 robots, 10 pedestrians and 720 beams per scan,
random actions. Episodes that end are reset, and resets are counted in the time (they build a
crowd and plan ten paths), so the figure is what a rollout loop sees. For scale, the last line
recalls the rates of two other crowd-navigation simulators, recorded when this one was specified
(not measured by this script): CrowdNav with 1 robot, 10 humans and no LiDAR, and IR-SIM with
3 LiDAR robots. Besides wall time it reports steps per second of the thread's CPU time, which
other processes on a busy machine barely change. `--breakdown` runs the steps once more with
every part of a step timed (exclusive CPU time, so the parts add up to the step; the timers
add a few µs per part) and prints µs per world step by part. `--overrides` changes the
scenario, e.g. `pedestrian_collision=body robot_routes=random` for the world before calibration.
Run:

    python benchmarks/bench_env.py [--steps 10000] [--repeats 3] [--breakdown]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import yaml  # noqa: E402
from _common import pin_to_one_core  # noqa: E402

from coopuq.sim import parallel_env  # noqa: E402

# (module, owner, attribute, part): what the breakdown times, where it exists in this checkout
PARTS = [
    ("coopuq.sim.env", "CoopNavEnv", "step", "env: actions, reward, infos"),
    ("coopuq.sim.env", None, "validate_actions", "env: actions, reward, infos"),
    ("coopuq.sim.world", "World", "distances_to_goal", "env: actions, reward, infos"),
    ("coopuq.sim.env", "CoopNavEnv", "_observe_all", "observations: frames, views"),
    ("coopuq.sim.env", None, "nearest_neighbours", "observations: neighbour rule"),
    ("coopuq.sim.world", "World", "step", "physics: velocities in, pymunk, poses out"),
    ("coopuq.sim.world", "World", "_read_back", "physics: velocities in, pymunk, poses out"),
    ("pymunk", "Space", "step", "physics: velocities in, pymunk, poses out"),
    ("coopuq.sim.world", None, "command_to_world", "robot controller"),
    ("coopuq.sim.world", None, "track_velocity", "robot controller"),
    ("coopuq.sim.world", None, "turn_heading", "robot controller"),
    ("coopuq.sim.world", None, "track_commands", "robot controller"),
    ("coopuq.sim.world", None, "turn_active", "robot controller"),
    ("coopuq.sim.pedestrians", "Crowd", "_update_intentions", "pedestrians: goals, waypoints"),
    ("coopuq.sim.navigation", "NavGraph", "shortest_path", "pedestrians: paths (NavGraph)"),
    ("coopuq.sim.navigation", "NavGraph", "segments_clear", "pedestrians: paths (NavGraph)"),
    ("coopuq.sim.navigation", "NavGraph", "is_free", "pedestrians: paths (NavGraph)"),
    ("coopuq.sim.navigation", "NavGraph", "sample_free", "pedestrians: paths (NavGraph)"),
    ("coopuq.sim.navigation", "NavGraph", "nearest_free", "pedestrians: paths (NavGraph)"),
    ("coopuq.sim.pedestrians", "Crowd", "plan", "pedestrians: ORCA (pyrvo)"),
    ("coopuq.sim.pedestrians", "Crowd", "preferred_velocities", "pedestrians: ORCA (pyrvo)"),
    ("coopuq.sim.pedestrians", "Crowd", "sync", "pedestrians: gait, legs"),
    ("coopuq.sim.pedestrians", "Crowd", "legs", "pedestrians: gait, legs"),
    ("coopuq.sim.world", "World", "_classify", "events: contacts, goals"),
    ("coopuq.sim.world", "World", "_leg_contacts", "events: contacts, goals"),
    ("coopuq.sim.world", "World", "scan", "LiDAR: circles, ray casting"),
    ("coopuq.sim.world", "World", "circles", "LiDAR: circles, ray casting"),
]


class Breakdown:
    """Exclusive wall time per part: a timed call's time minus that of the timed calls inside."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._inner: list[float] = []
        self._undo: list[tuple[object, str, object]] = []

    def install(self) -> None:
        import importlib

        for module, owner, name, part in PARTS:
            target = importlib.import_module(module)
            target = getattr(target, owner) if owner else target
            if name in vars(target):
                original = vars(target)[name]
                setattr(target, name, self._timed(original, part))
                self._undo.append((target, name, original))

    def remove(self) -> None:
        for target, name, original in reversed(self._undo):
            setattr(target, name, original)
        self._undo.clear()

    def _timed(self, fn, part: str):
        inner = self._inner

        def timed(*args, **kwargs):
            inner.append(0.0)
            t0 = time.thread_time()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.thread_time() - t0
                self.seconds[part] += elapsed - inner.pop()
                if inner:
                    inner[-1] += elapsed

        return timed


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run(
    steps: int,
    seed: int = 0,
    overrides: dict | None = None,
    timer: Breakdown | None = None,
    warmup: int = 3000,
) -> dict:
    """Time `steps` env steps after a warm-up; `timer` (installed after the warm-up) times the
    parts of step() only, not of resets."""
    overrides = {"num_pedestrians": [10, 10], "num_beams": 720, **(overrides or {})}
    env = parallel_env("test", **overrides)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(warmup):  # warm-up: JIT, the visibility-graph cache of the three layouts
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    resets, step_time, step_cpu, reset_time, memory = 0, 0.0, 0.0, 0.0, []
    if timer is not None:
        timer.install()
    for k in range(steps):
        if not env.agents:
            kept = dict(timer.seconds) if timer is not None else {}
            t0 = time.perf_counter()
            env.reset()
            reset_time += time.perf_counter() - t0
            resets += 1
            if timer is not None:
                timer.seconds = defaultdict(float, kept)
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents}
        t0, c0 = time.perf_counter(), time.thread_time()
        env.step(actions)
        step_cpu += time.thread_time() - c0
        step_time += time.perf_counter() - t0
        if k % (steps // 10) == 0:
            memory.append(rss_mib())
    memory.append(rss_mib())
    return {
        "steps": steps,
        "resets": resets,
        "step_time": step_time,
        "step_cpu": step_cpu,
        "reset_time": reset_time,
        "memory": memory,
    }


def breakdown(steps: int, overrides: dict, warmup: int) -> dict[str, float]:
    """µs per world step by part, over the measured steps of the same run (seed) as `run`."""
    timer = Breakdown()
    try:
        r = run(steps, overrides=overrides, timer=timer, warmup=warmup)
    finally:
        timer.remove()
    return {part: 1e6 * sec / r["steps"] for part, sec in timer.seconds.items()}


def parse_overrides(items: list[str]) -> dict:
    """key=value pairs, values read as YAML (numbers, lists, null)."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--overrides: expected key=value, got {item!r}")
        out[key] = yaml.safe_load(value)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=1, help="runs; the best is reported")
    parser.add_argument("--warmup", type=int, default=3000, help="untimed steps first")
    parser.add_argument("--breakdown", action="store_true", help="µs per step by part")
    parser.add_argument("--overrides", nargs="*", default=[], help="scenario key=value")
    args = parser.parse_args()
    overrides = parse_overrides(args.overrides)
    pin_to_one_core()
    runs = [run(args.steps, overrides=overrides, warmup=args.warmup) for _ in range(args.repeats)]
    r = min(runs, key=lambda x: x["step_time"])
    total = r["step_time"] + r["reset_time"]
    print("test scenario, 3 robots, 10 pedestrians, 720 beams, random actions, one core")
    if overrides:
        print(f"  overrides                     {overrides}")
    if args.repeats > 1:
        rates = ", ".join(f"{x['steps'] / x['step_time']:.0f}" for x in runs)
        cpu = ", ".join(f"{x['steps'] / x['step_cpu']:.0f}" for x in runs)
        print(f"  step() steps/s of each run    {rates}  (wall; best below)")
        print(f"  per CPU second, each run      {cpu}")
    print(f"  steps                         {r['steps']:>10d}  ({r['resets']} resets)")
    print(
        f"  step() only                   {r['steps'] / r['step_time']:>10.0f} steps/s  "
        f"({1e6 * r['step_time'] / r['steps']:.0f} µs/step)"
    )
    print(
        f"  step() per CPU second         {r['steps'] / r['step_cpu']:>10.0f} steps/s  "
        f"({1e6 * r['step_cpu'] / r['steps']:.0f} µs/step of this thread's CPU time)"
    )
    print(
        f"  including resets              {r['steps'] / total:>10.0f} steps/s  "
        f"({1e3 * r['reset_time'] / max(r['resets'], 1):.1f} ms/reset)"
    )
    mem = r["memory"]
    print(f"  RSS MiB over the run          {' '.join(f'{m:.1f}' for m in mem)}")
    print(f"  RSS growth over the run       {mem[-1] - mem[0]:+.1f} MiB")
    if args.breakdown:
        parts = breakdown(args.steps, overrides, args.warmup)
        print("  CPU µs per world step by part (exclusive; one more run, timers on):")
        for part, us in sorted(parts.items(), key=lambda kv: -kv[1]):
            print(f"    {part:<44} {us:>7.1f}")
        print(f"    {'sum (timers included)':<44} {sum(parts.values()):>7.1f}")
    print(
        "  other simulators, for scale (recorded when this one was specified, not measured "
        "here): CrowdNav 1,154 steps/s (1 robot, 10 humans, no LiDAR); "
        "IR-SIM 16 steps/s (3 LiDAR robots)"
    )


if __name__ == "__main__":
    main()
