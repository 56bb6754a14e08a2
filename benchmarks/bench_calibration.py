"""The world's difficulty against the paper's: Table II's NavMesh row and the stand-still hit rate.

NavMesh (shortest path on the static map, blind to pedestrians and robots) is the one row of
Table II that needs no learning, so it measures the world itself. The stand-still hit rate is
the chance that a robot that never moves is hit by a pedestrian within the 40 s episode: a floor
under any policy's collision rate with pedestrians.

    python benchmarks/bench_calibration.py                     # test + OOD scenarios, 300 episodes
    python benchmarks/bench_calibration.py --factors           # + the one-factor-at-a-time table
    python benchmarks/bench_calibration.py --episodes 100 --scenarios test --workers 2

Rates are given as mean ± std across the three robots (as the paper reports) and, in brackets,
the standard error of the pooled rate with episodes as clusters (robots of one episode are not
independent). Episode seeds start at 10,000 (`--seed0`), away from the seeds tests and examples
use; the calibration was tuned on seeds 10,000-10,149 and checked on 20,000+ (`--seed0 20000`).
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

PAPER = {"SR": 0.39, "CR_obs": 0.00, "CR_npc": 0.41, "CR_robot": 0.19, "TR": 0.00,
         "NT": 12.20, "PL": 13.89}  # fmt: skip
RATES = ("SR", "CR_obs", "CR_npc", "CR_robot", "TR")
EVENT_OF = {
    "SR": "goal",
    "CR_obs": "collision_obstacle",
    "CR_npc": "collision_human",
    "CR_robot": "collision_robot",
    "TR": "timeout",
}
SEED0 = 10_000

# One factor at a time: the calibrated test scenario with one value set back to the paper's
# text, to the authors' build or to what coopuq had before calibration (name, overrides).
FACTORS: list[tuple[str, dict]] = [
    ("calibrated test scenario", {}),
    ("arena: the paper's 10-15 m layouts (goals >= 7 m)", {"arena": "paper",
                                                           "robot_goal_distance": [7.0, 20.0]}),
    ("robot goals anywhere >= 5 m (authors)", {"robot_routes": "random",
                                               "robot_goal_distance": [5.0, 30.0]}),
    ("robot goals anywhere 12-20 m", {"robot_routes": "random"}),
    ("10 pedestrians (authors)", {"num_pedestrians": [10, 10]}),
    ("pedestrian speed 0.8-1.2 m/s (authors)", {"pedestrian_speed": [0.8, 1.2]}),
    ("pedestrians collide as body disks (paper radius)", {"pedestrian_collision": "body"}),
    ("pedestrian goals anywhere (paper)", {"pedestrian_goal_range": None}),
    ("pedestrian goal on arrival within 9 m (authors)", {"pedestrian_goal_rule": "arrival",
                                                         "pedestrian_goal_range": 9.0}),
    ("robot starts 1.5 m apart (authors)", {"robot_spacing": 1.5}),
    ("before calibration (coopuq 0.1 test scenario)", {
        "arena": "paper", "pedestrian_collision": "body", "pedestrian_speed": [0.8, 1.5],
        "pedestrian_goal_range": None, "robot_routes": "random",
        "robot_goal_distance": [4.0, 14.0]}),
]  # fmt: skip


def _episode(args: tuple[str, dict, int, str]) -> list[dict]:
    """One episode's per-robot outcomes: (event, time s, path length m, hit time s)."""
    from coopuq.baselines.navmesh import NavMeshPolicy
    from coopuq.metrics import robot_outcomes
    from coopuq.sim.env import CoopNavEnv
    from coopuq.sim.episode import run_episode
    from coopuq.sim.scenarios import load_scenario

    scenario, overrides, seed, mode = args
    env = _ENVS.get((scenario, repr(overrides)))
    if env is None:
        env = CoopNavEnv(load_scenario(scenario, **overrides))
        _ENVS[(scenario, repr(overrides))] = env
    if mode == "navmesh":
        policy = NavMeshPolicy(rng=np.random.default_rng(seed))
        reset = policy.reset
    else:

        def policy(e):
            return {a: np.zeros(2, np.float32) for a in e.agents}

        reset = None
    ep = run_episode(env, policy, seed=seed, reset_policy=reset)
    return robot_outcomes(ep)


_ENVS: dict = {}


def run_episodes(
    scenario: str, overrides: dict, episodes: int, mode: str, pool, seed0: int = SEED0
) -> list:
    jobs = [(scenario, overrides, seed0 + k, mode) for k in range(episodes)]
    return list(pool.map(_episode, jobs, chunksize=4))


def navmesh_row(per_episode: list[list[dict]]) -> dict:
    """Rates per robot index (mean ± std across robots), clustered SE; NT/PL over successes."""
    n_robots = len(per_episode[0])
    row = {}
    for key in RATES:
        hits = np.array([[r["event"] == EVENT_OF[key] for r in ep] for ep in per_episode], float)
        per_robot = hits.mean(axis=0)
        row[key] = (per_robot.mean(), per_robot.std(), hits.mean(axis=1).std() / np.sqrt(len(hits)))
    ok = [r for ep in per_episode for r in ep if r["event"] == "goal"]
    for key, field in (("NT", "time"), ("PL", "path_length")):
        per_robot = [
            np.mean([ep[i][field] for ep in per_episode if ep[i]["event"] == "goal"] or [np.nan])
            for i in range(n_robots)
        ]
        row[key] = (float(np.mean([r[field] for r in ok])) if ok else np.nan, np.nanstd(per_robot))
    return row


def standstill(per_episode: list[list[dict]]) -> tuple[float, float, float]:
    """(hit rate, its clustered SE, median time of a hit in s)."""
    hits = np.array([[r["event"] == "collision_human" for r in ep] for ep in per_episode], float)
    times = [r["time"] for ep in per_episode for r in ep if r["event"] == "collision_human"]
    se = hits.mean(axis=1).std() / np.sqrt(len(hits))
    return hits.mean(), se, float(np.median(times)) if times else float("nan")


def _fmt_rate(v: tuple) -> str:
    return f"{v[0]:.2f} ± {v[1]:.2f} [{v[2]:.3f}]"


def print_row_table(rows: list[tuple[str, dict, tuple]]) -> None:
    print("| setting | SR | CR obs | CR npc | CR robot | TR | NT s | PL m | stand-still hit |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(
        "| paper, NavMesh (Table II) | "
        + " | ".join(f"{PAPER[k]:.2f}" for k in RATES)
        + f" | {PAPER['NT']:.1f} | {PAPER['PL']:.1f} | – |"
    )
    for name, row, still in rows:
        cells = [_fmt_rate(row[k]) for k in RATES]
        cells += [
            f"{row['NT'][0]:.1f} ± {row['NT'][1]:.1f}",
            f"{row['PL'][0]:.1f} ± {row['PL'][1]:.1f}",
        ]
        cells.append(f"{still[0]:.2f} [{still[1]:.3f}], median {still[2]:.1f} s")
        print(f"| {name} | " + " | ".join(cells) + " |")


def measure(
    scenario: str, overrides: dict, episodes: int, still_episodes: int, pool, seed0: int = SEED0
):
    nav = run_episodes(scenario, overrides, episodes, "navmesh", pool, seed0)
    still = run_episodes(scenario, overrides, still_episodes, "still", pool, seed0)
    return navmesh_row(nav), standstill(still)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=300, help="NavMesh episodes per setting")
    p.add_argument("--still-episodes", type=int, default=None, help="default: --episodes")
    p.add_argument("--scenarios", nargs="*",
                   default=["test", "unseen_layouts", "dense_crowd", "rushing"])  # fmt: skip
    p.add_argument("--factors", action="store_true", help="also the one-factor table (test)")
    p.add_argument("--factor-episodes", type=int, default=None, help="default: --episodes")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed0", type=int, default=SEED0, help="first episode seed")
    args = p.parse_args()
    still_n = args.still_episodes or args.episodes
    ctx = multiprocessing.get_context("spawn")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers, mp_context=ctx) as pool:
        rows = []
        for scenario in args.scenarios:
            row, still = measure(scenario, {}, args.episodes, still_n, pool, args.seed0)
            rows.append((scenario, row, still))
        print(f"## NavMesh row, {args.episodes} episodes per scenario (seeds {args.seed0}+)\n")
        print_row_table(rows)
        if args.factors:
            frows = []
            fn = args.factor_episodes or args.episodes
            for name, overrides in FACTORS:
                row, still = measure("test", overrides, fn, fn, pool, args.seed0)
                frows.append((name, row, still))
                print(f"  {name}: done", file=sys.stderr, flush=True)
            print(f"\n## One factor at a time on the test scenario, {fn} episodes\n")
            print_row_table(frows)
    print(f"\n{time.perf_counter() - t0:.0f} s with {args.workers} workers")


if __name__ == "__main__":
    main()
