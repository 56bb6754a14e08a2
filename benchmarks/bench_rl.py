"""Policy training speed end to end: agent-steps/s of collection and update, with a breakdown.

    python benchmarks/bench_rl.py                      # perception (MAPPO), demo widths
    python benchmarks/bench_rl.py --method coopuq      # CoopUQ: early fusion, eq. 10-11, M = 4
    python benchmarks/bench_rl.py --method coopuq --decoder direct --threads 1 --envs 8
    python benchmarks/bench_rl.py --compare            # the preset beside the old defaults
    python benchmarks/bench_rl.py --method coopuq rl.accelerator=cuda   # the predictor on a GPU

Runs `coopuq.rl.train.train_policy` for a few iterations of the demo configuration (8 envs,
the demo policy network, the demo predictor with untrained weights: the cost of a forward does
not depend on them) and prints agent-steps/s over the timed iterations (the first is a warm-up
and is not counted) and the seconds per phase: simulation (VectorEnv.step), observation
(windows, grids and, within it, the predictor's forward), cost (eq. 12), policy (actor and
critic forward while collecting) and update (GAE and the PPO epochs). The headline figure is
simulated robot-seconds per wall-second (agent-steps/s × the decision interval in seconds),
collection and update together. `--compare` first runs the settings the presets had before
issue 18 (`BEFORE`: a decision every world step, separate critic encoders, 5 epochs of 10
minibatches) and then the current preset, in the same process, one after the other.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import torch

from coopuq.jobs.config import compose
from coopuq.jobs.policy import setup_for
from coopuq.models.cooperative import CooperativePredictor
from coopuq.rl.config import predictor_device
from coopuq.rl.train import train_policy

METHODS = {
    "perception": ["policy=perception", "fusion=none"],
    "coopuq": ["policy=coopuq", "fusion=early"],
    "prediction": ["policy=prediction", "fusion=none"],
}


# the demo preset before issue 18 (decision interval, shared encoder, update sizes)
BEFORE = [
    "rl.decision_interval=1",
    "net.share_encoder=false",
    "algo.epochs=5",
    "algo.minibatches=10",
    "policy.decoder=null",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", choices=sorted(METHODS), default="perception")
    parser.add_argument("--iterations", type=int, default=3, help="timed, after one warm-up")
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--rollout", type=int, default=100)
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--decoder", choices=("autoregressive", "direct"), default=None)
    parser.add_argument("--compare", action="store_true", help="BEFORE first, then the preset")
    parser.add_argument("overrides", nargs="*", help="more coopuq overrides (key=value)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    results = []
    for label, extra in ([("before", BEFORE)] if args.compare else []) + [("preset", [])]:
        results.append((label, measure(args, extra + args.overrides)))
    if args.compare:
        (_, before), (_, after) = results
        print(f"robot-s/s: before {before:.1f}, preset {after:.1f} ({after / before:.1f}x)")


def measure(args, more: list[str]) -> float:
    """One timed run (module docstring); prints its breakdown, returns robot-s/s."""
    overrides = METHODS[args.method] + [
        "job=policy",
        "out_dir=/tmp/bench_rl",
        f"rl.num_envs={args.envs}",
        f"rl.rollout={args.rollout}",
        f"rl.workers={args.workers}",
        "rl.progress=false",
        "rl.teacher.name=none",  # the warm start is a phase of its own, not a step of RL
        "rl.plot=false",
        f"rl.total_env_steps={args.envs * args.rollout * (args.iterations + 1)}",
        "rl.predictor_env_steps=null",  # else a predictor method runs the preset's own budget
        f"rl.checkpoint_every={args.iterations + 1}",
    ]
    if args.decoder:
        overrides.append(f"predictor.decoder={args.decoder}")
    cfg = compose(overrides + more)
    setup = setup_for(cfg)
    predictor = None
    if cfg.policy.uses_predictor:
        torch.manual_seed(0)
        pcfg = cfg.predictor
        if cfg.policy.decoder is not None:
            pcfg = dataclasses.replace(pcfg, decoder=cfg.policy.decoder)
        predictor = CooperativePredictor(pcfg, setup.fusion, setup.aggregate).eval()
        predictor.requires_grad_(False).to(predictor_device(cfg.rl.accelerator))
    with tempfile.TemporaryDirectory() as tmp:
        warm = train_policy(setup, Path(tmp) / "warm", predictor, stop_after=1)
        t0 = time.perf_counter()
        run = train_policy(setup, Path(tmp) / "run", predictor)
        wall = time.perf_counter() - t0
    rows = run["rows"][1:]  # the first iteration of the timed run includes start-up
    steps = sum(int(r["agent_steps"]) for r in rows)
    seconds = sum(float(r["agent_steps"]) / float(r["agent_steps_per_s"]) for r in rows)
    total = sum(run["timings"].values()) - run["timings"].get("predictor", 0.0)
    print(
        f"{args.method}: {cfg.algo.name}, {args.envs} envs x {args.rollout} steps, "
        f"threads {args.threads}, workers {args.workers}, "
        f"decoder {cfg.policy.decoder or cfg.predictor.decoder}, "
        f"samples {cfg.policy.samples}"
    )
    k, dt = cfg.rl.decision_interval, setup.env.dt
    robot_s = steps / seconds * k * dt
    print(
        f"agent-steps/s (iterations 2..{len(run['rows'])}): {steps / seconds:.1f} at a decision "
        f"every {k * dt:.1f} s = {robot_s:.1f} robot-s/s (shared encoder {cfg.net.share_encoder}"
        f", {cfg.algo.epochs} epochs x {cfg.algo.minibatches} minibatches)"
    )
    warm_s = warm["wall_s"]
    print(f"whole run: {run['agent_steps']} agent-steps in {wall:.1f} s (warm-up {warm_s:.1f} s)")
    for name, value in sorted(run["timings"].items(), key=lambda kv: -kv[1]):
        inside = "  (inside observation)" if name == "predictor" else ""
        print(f"  {name:12s} {value:7.2f} s  {100 * value / total:5.1f} %{inside}")
    return robot_s


if __name__ == "__main__":
    main()
