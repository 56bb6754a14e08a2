"""Milliseconds per lockstep step of E envs × R robots: simulation, grids, predictor.

    python benchmarks/bench_rl_observations.py [--envs 8] [--steps 60] [--threads 1 2]
                                               [--compile] [--only perception|coopuq]

Rows: the windows alone (one at a time, `OnlineWindows.windows`, against the batched
`windows_batched`) for none / early / late with delay 0 and 2, then the whole observation loop
(VectorEnv.step → PolicyObservations.push → build) for perception (none, early, late) and
CoopUQ (early, uncertainty fusion, observation "uncertainty", M = 4) with the demo predictor
(untrained weights: the cost is the same): the direct decoder with shared and with recomputed
messages, the autoregressive one, and with --compile the direct decoder through torch.compile
(its compilation, about a minute, is not timed). Actions head for the goal, so robots travel,
collide and reset as in training. Agent-steps/s count the E × R robots; the policy and the
update are not in these numbers.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.perception.config import WindowConfig
from coopuq.perception.online import OnlineWindows
from coopuq.rl.observations import ObservationConfig, PolicyObservations
from coopuq.rl.vector_env import VectorEnv
from coopuq.sim.scenarios import load_scenario


def heading_for_goal(batch) -> np.ndarray:
    norm = np.linalg.norm(batch.goal, axis=-1, keepdims=True)
    return batch.goal / np.maximum(norm, 1e-9)


def recorded_steps(cfg, envs: int, steps: int) -> tuple[list, np.ndarray]:
    with VectorEnv(cfg, envs, seed=0) as vec:
        batches = [vec.reset()]
        for _ in range(steps):
            batches.append(vec.step(heading_for_goal(batches[-1])))
        return batches, vec.beam_angles


def bench_windows(cfg, envs: int, steps: int) -> None:
    batches, angles = recorded_steps(cfg, envs, steps)
    print(f"windows of {envs} envs x {cfg.num_robots} robots, ms per step (median)")
    for fusion in ("none", "early", "late"):
        for delay in (0, 2):
            buf = OnlineWindows(
                WindowConfig(fusion=fusion, delay=delay),
                envs,
                cfg.num_robots,
                angles,
                cfg.max_range,
                cfg.robot.radius,
            )
            loop, batched = [], []
            for b in batches:
                starts = np.flatnonzero(b.episode_start.any(1) & (buf.steps > 0))
                if len(starts):
                    buf.reset(starts)
                buf.push(b.scans, b.poses, b.observed)
                t0 = time.perf_counter()
                buf.windows()
                t1 = time.perf_counter()
                buf.windows_batched()
                loop.append(t1 - t0)
                batched.append(time.perf_counter() - t1)
            print(
                f"  {fusion:5s} delay {delay}: windows() {np.median(loop) * 1e3:6.2f}"
                f"   windows_batched() {np.median(batched) * 1e3:6.2f}"
            )


def bench_loop(cfg, envs, steps, name, obs_cfg, fusion, predictor, runtime="channels_last"):
    with VectorEnv(cfg, envs, seed=0) as vec:
        obs = PolicyObservations(obs_cfg, cfg, envs, fusion, predictor, 0, runtime)
        batch = vec.reset()
        obs.push(batch)
        out = obs.build()
        for _ in range(5):  # warm-up
            batch = vec.step(heading_for_goal(batch))
            obs.push(batch)
            obs.build()
        obs.timings = dict.fromkeys(obs.timings, 0.0)
        sim = 0.0
        start = time.perf_counter()
        for _ in range(steps):
            t0 = time.perf_counter()
            batch = vec.step(heading_for_goal(batch))
            sim += time.perf_counter() - t0
            obs.push(batch)
            out = obs.build()
        total = time.perf_counter() - start
    per = 1e3 / steps
    agents = steps * envs * cfg.num_robots / total
    print(
        f"  {name:34s} {total * per:6.1f} ms/step = sim {sim * per:5.1f} + grids "
        f"{obs.timings['grids'] * per:5.1f} + predictor {obs.timings['predictor'] * per:6.1f}"
        f"  -> {agents:6.0f} agent-steps/s   maps {tuple(out['maps'].shape)}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--skip-windows", action="store_true")
    parser.add_argument("--only", choices=("perception", "coopuq"), default=None)
    args = parser.parse_args()
    cfg = load_scenario("train")
    if not args.skip_windows:
        bench_windows(cfg, args.envs, args.steps)
    for threads in args.threads:
        torch.set_num_threads(threads)
        print(f"observation loop, {args.envs} envs, torch threads {torch.get_num_threads()}")
        for fusion in ("none", "early", "late") if args.only != "coopuq" else ():
            name = f"perception {fusion}"
            bench_loop(cfg, args.envs, args.steps, name, ObservationConfig(), fusion, None)
        variants = [
            ("direct", "shared", "channels_last"),
            ("direct", "shared", "eager"),
            ("direct", "recompute", "channels_last"),
            ("autoregressive", "shared", "channels_last"),
        ]
        if args.compile:
            variants.append(("direct", "shared", "compile"))
        for decoder, messages, runtime in variants if args.only != "perception" else ():
            torch.manual_seed(0)
            pcfg = PredictorConfig.demo(decoder=decoder)
            model = CooperativePredictor(pcfg, "early", "uncertainty").eval()
            obs_cfg = ObservationConfig(obs="uncertainty", samples=4, messages=messages)
            name = f"CoopUQ M=4 {decoder} {messages} {runtime}"
            bench_loop(cfg, args.envs, args.steps, name, obs_cfg, "early", model, runtime)


if __name__ == "__main__":
    main()
