"""Hand-made `job=navigate` metrics.json files (the layout of coopuq/jobs/navigate.py) for the
Table II and Fig. 3 tests: each scenario is given by per-robot outcome counts, from which every
field is computed the way `coopuq.metrics.navigation.table2_metrics` does."""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from scipy.stats import binomtest

EPISODES = 10  # per scenario and seed
OUTCOMES = ("SR", "CR_obs", "CR_npc", "CR_robot", "TR")


def rate(counts: list[int], episodes: int = EPISODES) -> dict:
    """A rate over robots × episodes from each robot slot's count of that outcome."""
    per_robot = [c / episodes for c in counts]
    count, n = sum(counts), episodes * len(counts)
    ci = binomtest(count, n).proportion_ci(method="wilson") if n else None
    return {
        "mean": count / n,
        "per_robot": per_robot,
        "robot_std": statistics.pstdev(per_robot),
        "count": count,
        "n": n,
        "ci95": [float(ci.low), float(ci.high)] if ci else [None, None],
    }


def mean(per_robot: list[float | None], n: int) -> dict:
    kept = [v for v in per_robot if v is not None]
    return {
        "mean": statistics.fmean(kept) if kept else None,
        "per_robot": per_robot,
        "robot_std": statistics.pstdev(kept) if kept else None,
        "n": n,
    }


def scenario(outcomes: dict[str, list[int]], nt: float = 12.0, episodes: int = EPISODES) -> dict:
    """A scenario's block; `outcomes` gives per-slot counts for some of SR, CR_obs, CR_npc,
    CR_robot (TR takes the rest); NT, PL, AA, ... per robot from `nt`."""
    counts = {k: outcomes.get(k, [0, 0, 0]) for k in OUTCOMES[:-1]}
    counts["TR"] = [episodes - sum(c[k] for c in counts.values()) for k in range(3)]
    assert min(counts["TR"]) >= 0
    collided = [sum(counts[k][slot] for k in ("CR_obs", "CR_npc", "CR_robot")) for slot in range(3)]
    successes = sum(counts["SR"])
    metrics = {k: rate(counts[k], episodes) for k in OUTCOMES}
    metrics["CR"] = rate(collided, episodes)
    robots = 3 * episodes
    metrics |= {
        "NT": mean([nt, nt + 1.0, nt + 2.0], successes),
        "PL": mean([nt + 2.0, nt + 3.0, nt + 4.0], successes),
        "AA": mean([0.10, 0.12, 0.14], robots),
        "AA_authors": mean([1.5, 1.6, 1.7], robots),
        "ITR": mean([0.05, 0.06, 0.07], robots),
        "SD": mean([0.3, None, 0.4], 4),
    }
    return {"episodes": episodes, "robots": robots, "wall_s": 1.0, "metrics": metrics}


def job(method: str, fusion: str, seed: int, scenarios: dict[str, dict], **extra) -> dict:
    return {
        "job": "navigate",
        "method": method,
        "fusion": fusion,
        "seed": seed,
        "eval_seed": 10000,
        "episodes": EPISODES,
        "deterministic": True,
        "privileged": method == "orca",
        "scale": "smoke",
        "personal_space": 0.5,
        "scenarios": scenarios,
        **extra,
    }


def write(root: Path, name: str, data) -> Path:
    """`root/name/metrics.json` holding `data` (text as it is, anything else as JSON)."""
    path = root / name / "metrics.json"
    path.parent.mkdir(parents=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


OOD = ("unseen_layouts", "dense_crowd", "rushing")


def sweep(root: Path) -> Path:
    """Two seeds of CoopUQ (early) in all four scenarios, one of NavMesh in all four, one of
    prediction (late) and of ORCA in `test` only; written out of Table II's order."""
    coopuq = [
        {"SR": [6, 7, 8], "CR_obs": [1, 0, 1], "CR_npc": [2, 1, 0], "CR_robot": [0, 1, 0]},
        {"SR": [5, 5, 8], "CR_obs": [0, 1, 0], "CR_npc": [3, 2, 1], "CR_robot": [1, 0, 0]},
    ]
    for seed, outcomes in enumerate(coopuq):
        blocks = {"test": scenario(outcomes, nt=10.0 + seed)}
        blocks |= {s: scenario({"SR": [4, 5, 6], "CR_npc": [5, 4, 3]}) for s in OOD}
        name = f"{seed}-coopuq-early-seed{seed}"
        write(root / "multirun", name, job("coopuq", "early", seed, blocks))
    navmesh = {s: scenario({"SR": [4, 4, 3], "CR_npc": [4, 5, 6]}) for s in ("test", *OOD)}
    write(root / "multirun", "2-navmesh", job("navmesh", "none", 0, navmesh))
    write(root, "3-orca", job("orca", "none", 0, {"test": scenario({"SR": [9, 9, 10]})}))
    write(root, "4-prediction", job("prediction", "late", 3, {"test": scenario({"SR": [7, 7, 7]})}))
    return root
