"""Table I (OGM prediction under cooperation settings) from a sweep directory.

Every prediction job writes `metrics.json`:

    {"job": "predict", "fusion": ..., "labels": "fused_scans", "rows": [
        {"cooperation": "none" | "early" | "late" | "middle" | "persistence",
         "aggregate": "none" | "max" | "uncertainty" | "early",
         "decoder": "autoregressive" | "direct" | null,
         "conditions": {"no_delay" | "delay" | "noise": {metric: {"mean": [h], "std": [h]}}},
         "oracle": {metric: {"mean": [h], "std": [h]}},   # optional: scored on true occupancy
         "fps": float, "fps_spread": [lo, hi],             # optional spread (older: fps_std)
         "bandwidth_MBps": float | null}, ...]}

This module merges the jobs of a sweep into table rows, one per (cooperation, aggregate,
decoder, labels) and horizon (1 and h), averaging over jobs that repeat a row (training
seeds), with the paper's figures beside ours; `coopuq.report.table1_formats` writes them as
Markdown, CSV and LaTeX. Files without `decoder`, `labels`, `oracle` or `fps_spread` (written
before those fields) still load: the missing parts are shown as not measured.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from coopuq.io import read_json, write_text_atomic
from coopuq.report.paper import METHOD_NAMES, ORDER, TABLE1

CONDITIONS = ("no_delay", "delay", "noise")
DECODER_ORDER = ("autoregressive", "direct", None)

Cell = tuple[float, float | None]  # mean, std (None: not known)


def _read_metrics(path: Path) -> dict:
    try:
        data = read_json(path, what="metrics.json")
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a JSON object")
    return data


def collect(sweep_dir: Path) -> list[dict]:
    """All prediction-job metrics under `sweep_dir` (recursively), in a stable order; a
    metrics.json that is not valid or lacks a field the table needs is a one-line error."""
    out = []
    for path in sorted(Path(sweep_dir).rglob("metrics.json")):
        data = _read_metrics(path)
        if data.get("job") != "predict":
            continue
        missing = [k for k in ("fusion", "rows") if k not in data]
        if missing or not isinstance(data.get("rows"), list):
            raise ValueError(f"{path}: a predict job's metrics without {missing or ['rows']}")
        data["_path"] = str(path)
        out.append(data)
    return out


def _number(value) -> float | None:
    """A finite float, or None for a missing or NaN value."""
    if value is None:
        return None
    value = float(value)
    return None if math.isnan(value) else value


def _cell(values: list[Cell]) -> Cell:
    """Mean over jobs (seeds) of per-job means; std across jobs if several, else the job's
    own std (over its evaluation seeds). (NaN, None) when no job has the value."""
    kept = [(m, s) for m, s in values if m is not None]
    if not kept:
        return (math.nan, None)
    means = [m for m, _ in kept]
    mean = sum(means) / len(means)
    if len(means) > 1:
        std = math.sqrt(sum((m - mean) ** 2 for m in means) / (len(means) - 1))
    else:
        std = kept[0][1]
    return mean, std


def _step(block: dict, metric: str, h: int) -> Cell:
    """(mean, std) of `metric` at horizon step h (1-based) from a {metric: {"mean", "std"}}."""
    entry = block[metric]
    std = entry.get("std")
    return _number(entry["mean"][h - 1]), None if std is None else _number(std[h - 1])


def _metrics(blocks: list[dict]) -> list[str]:
    """Metric names in the order they first appear (the order the jobs wrote them)."""
    seen: dict[str, None] = {}
    for block in blocks:
        seen.update(dict.fromkeys(block))
    return list(seen)


def _scores(blocks: list[dict], h: int) -> dict[str, Cell]:
    """{metric: cell at step h} merged over the jobs' blocks of one condition."""
    return {
        metric: _cell([_step(b, metric, h) for b in blocks if metric in b])
        for metric in _metrics(blocks)
    }


def _fps(variants: list[dict]) -> tuple[float, float | None, float | None]:
    """(value, lo, hi): the mean of the jobs' FPS and the widest (lo, hi) spread any gave."""
    values = [v for v in (_number(x.get("fps")) for x in variants) if v is not None]
    spreads = [x["fps_spread"] for x in variants if x.get("fps_spread") is not None]
    if not values:
        return (math.nan, None, None)
    value = sum(values) / len(values)
    if not spreads:
        return (value, None, None)
    return (value, min(float(s[0]) for s in spreads), max(float(s[1]) for s in spreads))


def _horizon(variant: dict) -> int:
    block = variant["conditions"]["no_delay"]
    return len(next(iter(block.values()))["mean"])


def _order(key: tuple) -> tuple:
    coop, agg, decoder, labels = key
    pair = (coop, agg)
    return (
        ORDER.index(pair) if pair in ORDER else len(ORDER),
        pair,
        DECODER_ORDER.index(decoder) if decoder in DECODER_ORDER else len(DECODER_ORDER),
        str(decoder),
        str(labels),
    )


def _names(key: tuple, decoders: set, labels: set) -> tuple[str, str]:
    """(method, cooperation) of a row; the decoder (labels) joins the name only where the table
    holds more than one, so rows of one mode stay apart and a uniform table stays short."""
    coop, agg, decoder, label = key
    method, name = METHOD_NAMES.get((coop, agg), ("Ours", f"{coop} ({agg})"))
    if len(decoders) > 1 and decoder is not None:
        name += f" ({decoder})"
    if len(labels) > 1:
        name += f" [{label or 'labels not recorded'}]"
    return method, name


def rows(jobs: list[dict]) -> list[dict]:
    """Table rows, one per (cooperation, aggregate, decoder, labels) and horizon in (1, h).

    Each row: method, cooperation (display names), fusion, aggregate, decoder, labels, horizon,
    seeds (jobs merged), ours {condition: {metric: (mean, std)}}, oracle {metric: (mean, std)}
    (empty without oracle scores), bandwidth (mean, std), fps (value, lo, hi), paper (the
    paper's figures for this row and horizon, `coopuq.report.paper.TABLE1`; empty if none).
    """
    grouped: dict[tuple, list[dict]] = {}
    for job in jobs:
        for variant in job["rows"]:
            key = (
                variant["cooperation"],
                variant["aggregate"],
                variant.get("decoder"),
                job.get("labels"),
            )
            grouped.setdefault(key, []).append(variant)
    decoders = {k[2] for k in grouped if k[2] is not None}  # persistence has none
    labels = {k[3] for k in grouped}
    table = []
    for key in sorted(grouped, key=_order):
        variants = grouped[key]
        method, name = _names(key, decoders, labels)
        for h in sorted({1, _horizon(variants[0])}):
            ours = {}
            for cond in CONDITIONS:
                blocks = [v["conditions"][cond] for v in variants if cond in v["conditions"]]
                if blocks:
                    ours[cond] = _scores(blocks, h)
            oracle_blocks = [v["oracle"] for v in variants if v.get("oracle")]
            table.append(
                {
                    "method": method,
                    "cooperation": name,
                    "fusion": key[0],
                    "aggregate": key[1],
                    "decoder": key[2],
                    "labels": key[3],
                    "horizon": h,
                    "seeds": len(variants),
                    "ours": ours,
                    "oracle": _scores(oracle_blocks, h) if oracle_blocks else {},
                    "bandwidth": _cell(
                        [(_number(v.get("bandwidth_MBps")), None) for v in variants]
                    ),
                    "fps": _fps(variants),
                    "paper": TABLE1.get(key[:2], {}).get(h, {}),
                }
            )
    return table


def _distinct(values, kind: type) -> list:
    """The distinct well-typed values (a garbled header field reads as not recorded)."""
    return sorted({v for v in values if isinstance(v, kind) and not isinstance(v, bool)})


def setup(jobs: list[dict]) -> dict:
    """What the table's header states, each as the distinct values over the jobs: scales,
    training steps and batch size of the predictors, test windows per condition and seed,
    and the machines the FPS were measured on (`coopuq.machine`)."""
    from coopuq.machine import machine_text

    trains = [j.get("train") if isinstance(j.get("train"), dict) else {} for j in jobs]
    return {
        "scales": _distinct((j.get("scale") for j in jobs), str),
        "steps": _distinct((t.get("steps") for t in trains), int),
        "batch_sizes": _distinct((j.get("train_batch_size") for j in jobs), int),
        "windows": _distinct((j.get("eval_windows") for j in jobs), int),
        "machines": sorted({machine_text(j.get("machine")) for j in jobs}),
    }


def write_table1(sweep_dir: Path) -> list[Path]:
    """Write table1.{md,csv,tex} into `sweep_dir` (and table1_oracle.tex where rows have
    oracle scores); returns the paths (empty if the sweep has no prediction jobs)."""
    from coopuq.report.table1_formats import csv_text, latex, latex_oracle, markdown

    sweep_dir = Path(sweep_dir)
    jobs = collect(sweep_dir)
    if not jobs:
        return []
    try:
        table = rows(jobs)
    except (KeyError, TypeError, IndexError, ValueError, StopIteration) as err:
        raise ValueError(
            f"{sweep_dir}: a predict job's metrics.json has an unexpected layout "
            f"({type(err).__name__}: {err})"
        ) from None
    files = [
        ("table1.md", markdown(table, setup(jobs))),
        ("table1.csv", csv_text(table)),
        ("table1.tex", latex(table)),
    ]
    oracle = sweep_dir / "table1_oracle.tex"
    if any(r["oracle"] for r in table):
        files.append((oracle.name, latex_oracle(table)))
    else:
        oracle.unlink(missing_ok=True)  # an earlier run's, which these jobs would contradict
    return [write_text_atomic(sweep_dir / name, text, owner="report") for name, text in files]
