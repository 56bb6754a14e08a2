"""Evaluation speed (job=navigate): agent-steps/s and episodes/s per method.

    python benchmarks/bench_navigate.py                          # navmesh, orca, perception, coopuq
    python benchmarks/bench_navigate.py --methods coopuq --decoder direct --envs 10

Runs `--episodes` evaluation episodes of the test world (`--max-steps` long) per method with
the job's own runners: the baselines' `run_episode` one episode at a time, a learned policy's
`policy_episodes` (E lockstep envs, one batched predictor and actor forward per step) with an
untrained demo actor and predictor (the cost of a forward does not depend on the weights).
Prints agent-steps/s (robot steps in the world, over the wall time) and episodes/s.
"""

from __future__ import annotations

import argparse
import time

import torch

from coopuq.jobs.config import compose
from coopuq.jobs.navigate import NavigateConfig, baseline_episodes
from coopuq.jobs.policy import setup_for
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.policy import Actor
from coopuq.rl.evaluate import policy_episodes
from coopuq.sim.scenarios import load_scenario

LEARNED = {"perception": "fusion=none", "prediction": "fusion=none", "coopuq": "fusion=early"}


def agent_steps(episodes) -> int:
    return sum(ep.end_step[a] for ep in episodes for a in ep.agents)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", default=["navmesh", "orca", "perception", "coopuq"])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--envs", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--decoder", choices=("autoregressive", "direct"), default="direct")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    env = load_scenario("test", max_steps=args.max_steps)
    options = NavigateConfig(episodes=args.episodes, num_envs=args.envs)
    print(
        f"test world, {args.episodes} episodes of <= {args.max_steps} steps, {args.envs} envs, "
        f"threads {args.threads}, decoder {args.decoder}"
    )
    for method in args.methods:
        t0 = time.perf_counter()
        if method in LEARNED:
            cfg = compose(
                [f"policy={method}", LEARNED[method], "job=policy", "out_dir=/tmp/bench_nav",
                 f"predictor.decoder={args.decoder}"]
            )  # fmt: skip
            setup = setup_for(cfg)
            torch.manual_seed(0)
            predictor = None
            if cfg.policy.uses_predictor:
                predictor = CooperativePredictor(cfg.predictor, setup.fusion, setup.aggregate)
                predictor.eval().requires_grad_(False)
            actor = Actor(setup.net).eval()
            eps = policy_episodes(actor, setup, predictor, env, args.episodes, 10_000, args.envs)
        else:
            eps = baseline_episodes(method, env, options, lambda ep: None)
        wall = time.perf_counter() - t0
        n = agent_steps(eps)
        print(
            f"{method:12s} {n / wall:8.1f} agent-steps/s  {len(eps) / wall:6.2f} episodes/s  "
            f"({n} agent-steps in {wall:.1f} s)"
        )


if __name__ == "__main__":
    main()
