"""Table II (navigation in distribution) from the navigate jobs of a sweep directory.

Every navigate job (one method × one cooperation mode × one training seed, evaluated on
several scenarios) writes `metrics.json` (coopuq/jobs/navigate.py):

    {"job": "navigate", "method": "coopuq", "fusion": "early", "seed": 0, "eval_seed": 10000,
     "episodes": 100, "privileged": false, "personal_space": 0.5,
     "scenarios": {"test": {"episodes": 100, "robots": 300, "metrics": {
         "SR": {"mean", "per_robot", "robot_std", "count", "n", "ci95"},   # every rate
         "NT": {"mean", "per_robot", "robot_std", "n"}, ...}}, ...}}       # every mean

(the metrics are what `coopuq.metrics.navigation.table2_metrics` returns; NaN is null). This
module merges the jobs of one (method, fusion) over their seeds, per scenario and metric: the
mean over seeds of each seed's mean; ± the sample std across seeds where two or more seeds
have the scenario, else the job's std across its robots (the paper's ±); for every rate the
counts pooled over seeds and their Wilson 95 % interval. Two jobs of one (method, fusion,
seed) are an error naming both files. `coopuq.report.table2_formats` writes the table as
Markdown, CSV and LaTeX, its rows in the paper's order; `coopuq.report.fig3` draws the
out-of-distribution scenarios from the same merged rows.

A metrics.json that is not JSON, or that names no job, is reported by
`coopuq.report.callback.jobs_in`, which both entry points (the multirun callback and
`python -m coopuq.report`) run first; here it is passed over quietly. A navigate job whose
metrics lack or garble a field this table reads is skipped with one line naming the file and
the field.
"""

from __future__ import annotations

import math
import re
import statistics
from collections.abc import Callable
from pathlib import Path

from coopuq.checks import describe, integer, real_number
from coopuq.io import read_json, write_bytes_atomic, write_text_atomic
from coopuq.metrics.intervals import wilson_interval
from coopuq.report.paper import OOD_SCENARIOS, TABLE2, TABLE2_NAMES, TABLE2_ORDER

JOB = "navigate"
SCENARIO = "test"  # Table II is the in-distribution test
SCENARIOS = (SCENARIO, *OOD_SCENARIOS)
RATES = ("SR", "CR", "CR_obs", "CR_npc", "CR_robot", "TR")
MEANS = ("NT", "PL", "AA", "AA_authors", "ITR", "SD")
METRICS = RATES + MEANS
COOPERATION = {"none": "No", "late": "Late", "early": "Early", "middle": "Middle"}


def _value(where: str, value) -> float | None:
    """A finite float, None for null or NaN; anything else (text, inf) a ValueError."""
    if value is None:
        return None
    number = real_number(value)
    if number is None or math.isinf(number):
        raise ValueError(f"{where} must be a number or null, got {describe(value)}")
    return None if math.isnan(number) else number


def _metric(where: str, name: str, entry) -> dict:
    """The fields of one metric this table reads: mean, robot_std and, for rates, count, n."""
    if not isinstance(entry, dict):
        raise ValueError(f"{where} must be an object, got {describe(entry)}")
    out = {
        "mean": _value(f"{where}.mean", entry.get("mean")),
        "robot_std": _value(f"{where}.robot_std", entry.get("robot_std")),
    }
    if name in RATES:
        count = integer(f"{where}.count", entry.get("count"), minimum=0)
        n = integer(f"{where}.n", entry.get("n"), minimum=0)
        if count > n:
            raise ValueError(f"{where}.count ({count}) exceeds {where}.n ({n})")
        out |= {"count": count, "n": n}
    return out


def _scenario(where: str, block) -> dict:
    if not isinstance(block, dict) or not isinstance(block.get("metrics"), dict):
        raise ValueError(f"{where}.metrics must be an object")
    episodes = block.get("episodes")
    return {
        "episodes": None if episodes is None else integer(f"{where}.episodes", episodes, 0),
        "metrics": {
            name: _metric(f"{where}.metrics.{name}", name, entry)
            for name, entry in block["metrics"].items()
            if name in METRICS
        },
    }


def parse_job(data: dict, path: Path) -> dict:
    """The fields of one navigate job's metrics.json that Table II and Fig. 3 read, checked;
    a ValueError naming the first bad field otherwise."""
    for key in ("method", "fusion"):
        if not isinstance(data.get(key), str) or not data[key]:
            raise ValueError(f"{key} must be a name, got {describe(data.get(key))}")
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, dict):
        raise ValueError(f"scenarios must be an object, got {describe(scenarios)}")
    eval_seed, space = data.get("eval_seed"), data.get("personal_space")
    scale, steps, budget = data.get("scale"), data.get("max_steps"), data.get("policy_env_steps")
    for key in ("scale", "warm_start", "shipped"):
        if data.get(key) is not None and not isinstance(data.get(key), str):
            raise ValueError(f"{key} must be a name or null, got {describe(data.get(key))}")
    return {
        "path": str(path),
        "method": data["method"],
        "fusion": data["fusion"],
        "seed": integer("seed", data.get("seed")),
        "eval_seed": None if eval_seed is None else integer("eval_seed", eval_seed),
        "privileged": data.get("privileged") is True or data["method"] == "orca",
        "personal_space": _value("personal_space", space),
        "scale": scale,  # the fields of the table's header (null in older files)
        "max_steps": None if steps is None else integer("max_steps", steps, 1),
        "policy_env_steps": None if budget is None else integer("policy_env_steps", budget, 0),
        "warm_start": data.get("warm_start"),  # null: a baseline, or a file older than these
        "shipped": data.get("shipped"),
        "scenarios": {
            str(name): _scenario(f"scenarios.{name}", block) for name, block in scenarios.items()
        },
    }


def collect(sweep_dir: Path, skipped: Callable[[str], None] = print) -> list[dict]:
    """Every navigate job under `sweep_dir` (recursively, in path order), parsed; one whose
    fields are wrong is left out with one line through `skipped`."""
    jobs = []
    for path in sorted(Path(sweep_dir).rglob("metrics.json")):
        try:
            data = read_json(path, what="metrics.json")
        except (OSError, ValueError):
            continue  # reported by coopuq.report.callback.jobs_in
        if not isinstance(data, dict) or data.get("job") != JOB:
            continue
        try:
            jobs.append(parse_job(data, path))
        except ValueError as err:
            skipped(f"report   skipped {path}: a navigate job's metrics.json: {err}")
    return jobs


def _by_seed(jobs: list[dict]) -> dict[tuple[str, str], dict[int, dict]]:
    """(method, fusion) -> seed -> job; a second job of one (method, fusion, seed) is an error."""
    groups: dict[tuple[str, str], dict[int, dict]] = {}
    for job in jobs:
        seeds = groups.setdefault((job["method"], job["fusion"]), {})
        first = seeds.setdefault(job["seed"], job)
        if first is not job:
            raise ValueError(
                f"{first['path']} and {job['path']}: two navigate jobs of method={job['method']} "
                f"fusion={job['fusion']} seed={job['seed']}; a sweep holds one job per seed "
                "(move one of them out of the sweep)"
            )
    return groups


def merge(name: str, entries: list[dict], across_seeds: bool) -> dict:
    """One metric of one scenario over the seeds that measured it (`entries`, one per seed).

    mean: the mean of the seeds' means (those not null). std: their sample std (ddof 1) when
    `across_seeds` (two or more seeds ran the scenario; None if fewer than two have a value),
    else the one job's std across its robots. Rates also get count and n summed over the seeds,
    the pooled rate count / n and its Wilson 95 % interval ci95 ((nan, nan) when n is 0).
    """
    means = [e["mean"] for e in entries if e["mean"] is not None]
    if across_seeds:
        std = statistics.stdev(means) if len(means) >= 2 else None
    else:
        std = entries[0]["robot_std"] if entries else None
    out = {"mean": statistics.fmean(means) if means else None, "std": std, "values": len(means)}
    if name in RATES:
        count, n = sum(e["count"] for e in entries), sum(e["n"] for e in entries)
        out |= {
            "count": count,
            "n": n,
            "pooled": count / n if n else None,
            "ci95": wilson_interval(count, n),
        }
    return out


def _scenario_order(name: str) -> tuple:
    return (SCENARIOS.index(name), "") if name in SCENARIOS else (len(SCENARIOS), name)


def _row_order(key: tuple[str, str]) -> tuple:
    return (TABLE2_ORDER.index(key), "", "") if key in TABLE2_ORDER else (len(TABLE2_ORDER), *key)


def _names(key: tuple[str, str], privileged: bool) -> tuple[str, str]:
    """(method, cooperation) as the table prints them; a row the paper lacks by its raw names."""
    method, fusion = key
    name, coop = TABLE2_NAMES.get(key, (method, COOPERATION.get(fusion, fusion)))
    if privileged and "privileged" not in name:
        name += " (privileged)"
    return name, coop


def _merged_scenario(jobs: list[dict], scenario: str) -> dict:
    blocks = [j["scenarios"][scenario] for j in jobs]
    across_seeds = len(jobs) >= 2
    names = [m for m in METRICS if any(m in b["metrics"] for b in blocks)]
    return {
        "seeds": [j["seed"] for j in jobs],
        "episodes": [b["episodes"] for b in blocks],
        "eval_seeds": [j["eval_seed"] for j in jobs],
        "spread": "seeds" if across_seeds else "robots",
        "metrics": {
            m: merge(m, [b["metrics"][m] for b in blocks if m in b["metrics"]], across_seeds)
            for m in names
        },
    }


def rows(jobs: list[dict]) -> list[dict]:
    """One row per (method, fusion), in Table II's order (ORCA beneath, rows the paper lacks
    after it), with every scenario any of its seeds ran.

    Each row: method, fusion, name, cooperation (as printed), privileged, seeds (sorted), files,
    personal_space, scales, max_steps, policy_env_steps, warm_start, shipped (the distinct
    values), scenarios
    {scenario: {seeds, episodes, eval_seeds (per seed, in seed order), spread ("seeds" or
    "robots": what ± is across), metrics {metric: `merge`}}}, paper (Table II's {metric:
    (mean, std)}; empty for a row it lacks).
    """
    table = []
    for key, by_seed in sorted(_by_seed(jobs).items(), key=lambda kv: _row_order(kv[0])):
        seeded = [by_seed[s] for s in sorted(by_seed)]
        privileged = any(j["privileged"] for j in seeded)
        name, coop = _names(key, privileged)
        present = {s for j in seeded for s in j["scenarios"]}
        table.append(
            {
                "method": key[0],
                "fusion": key[1],
                "name": name,
                "cooperation": coop,
                "privileged": privileged,
                "seeds": sorted(by_seed),
                "files": [j["path"] for j in seeded],
                "personal_space": sorted({j["personal_space"] for j in seeded} - {None}),
                "scales": sorted({j["scale"] for j in seeded} - {None}),
                "max_steps": sorted({j["max_steps"] for j in seeded} - {None}),
                "policy_env_steps": sorted({j["policy_env_steps"] for j in seeded} - {None}),
                "warm_start": sorted({j["warm_start"] for j in seeded} - {None}),
                "shipped": sorted({j["shipped"] for j in seeded} - {None}),
                "scenarios": {
                    s: _merged_scenario([j for j in seeded if s in j["scenarios"]], s)
                    for s in sorted(present, key=_scenario_order)
                },
                "paper": TABLE2.get(key, {}),
            }
        )
    return table


def table2_rows(table: list[dict]) -> list[dict]:
    """The rows that ran Table II's scenario (`test`)."""
    return [r for r in table if SCENARIO in r["scenarios"]]


CURVES = "learning_curves.png"  # what a navigate job of a learned policy copies beside it
CURVES_MAX_BYTES = 16 << 20
PLAIN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")


def copy_learning_curves(sweep_dir: Path, jobs: list[dict]) -> list[Path]:
    """Each navigate job's learning curves, copied beside Table II as
    learning_curves_<method>_<fusion>_seed<k>.png; a job without them, with names that are not
    plain, or whose file is not a regular file of sane size is passed over."""
    out = []
    for job in jobs:
        source = Path(job["path"]).parent / CURVES
        names = (job["method"], job["fusion"])
        if source.parent == sweep_dir or not all(PLAIN.fullmatch(n) for n in names):
            continue
        if source.is_symlink() or not source.is_file():
            continue
        if source.stat().st_size > CURVES_MAX_BYTES:
            continue
        target = sweep_dir / f"learning_curves_{names[0]}_{names[1]}_seed{job['seed']}.png"
        out.append(write_bytes_atomic(target, source.read_bytes(), owner="report"))
    return out


def write_table2(sweep_dir: Path, skipped: Callable[[str], None] = print) -> list[Path]:
    """Write table2.{md,csv,tex} into `sweep_dir` from every navigate job under it (scenario
    `test`), and copy the learned policies' learning curves beside them; returns the paths,
    empty when no navigate job ran `test`."""
    from coopuq.report.table2_formats import csv_text, latex, markdown

    sweep_dir = Path(sweep_dir)
    jobs = collect(sweep_dir, skipped)
    table = table2_rows(rows(jobs))
    if not table:
        return []
    files = [
        ("table2.md", markdown(table)),
        ("table2.csv", csv_text(table)),
        ("table2.tex", latex(table)),
    ]
    paths = [write_text_atomic(sweep_dir / name, text, owner="report") for name, text in files]
    return paths + copy_learning_curves(sweep_dir, jobs)
