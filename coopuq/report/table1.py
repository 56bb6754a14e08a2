"""Table I (OGM prediction under cooperation settings) from a sweep directory.

Every prediction job writes `metrics.json` with one row per evaluated variant (fusion mode and
aggregate) holding per-horizon SSIM, WMSE and IoU for each evaluation condition (mean and std
over evaluation seeds), the measured bandwidth and FPS. This module merges the jobs of a sweep
into one table with the paper's figures beside ours, as Markdown, CSV and LaTeX.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from coopuq.io import write_text_atomic
from coopuq.report.paper import METHOD_NAMES, ORDER, TABLE1

CONDITIONS = (("no_delay", ""), ("delay", "_delay"), ("noise", "_noise"))
COLUMNS = [
    ("ssim", "SSIM ↑"),
    ("ssim_delay", "SSIM 200 ms ↑"),
    ("ssim_noise", "SSIM noise ↑"),
    ("wmse", "WMSE ↓"),
    ("wmse_delay", "WMSE 200 ms ↓"),
    ("iou", "IoU ↑"),
    ("iou_delay", "IoU 200 ms ↑"),
    ("bandwidth", "Bandwidth MB/s ↓"),
    ("fps", "FPS ↑"),
]


def _read_metrics(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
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


def _cell(values: list[tuple[float, float | None]]) -> tuple[float, float | None]:
    """Mean over jobs (seeds) of per-job means; std across jobs if several, else the job's."""
    means = [m for m, _ in values if m is not None and not math.isnan(m)]
    if not means:
        return (math.nan, None)
    mean = sum(means) / len(means)
    if len(means) > 1:
        std = math.sqrt(sum((m - mean) ** 2 for m in means) / (len(means) - 1))
    else:
        std = values[0][1]
    return mean, std


def rows(jobs: list[dict]) -> list[dict]:
    """Table rows: one per (cooperation, aggregate, horizon) with our and the paper's values."""
    grouped: dict[tuple, list[dict]] = {}
    for job in jobs:
        for variant in job["rows"]:
            grouped.setdefault((variant["cooperation"], variant["aggregate"]), []).append(variant)
    table = []
    for key in sorted(grouped, key=lambda k: ORDER.index(k) if k in ORDER else len(ORDER)):
        variants = grouped[key]
        horizon = len(variants[0]["conditions"]["no_delay"]["ssim"]["mean"])
        for h in sorted({1, horizon}):
            ours = {}
            for cond, suffix in CONDITIONS:
                for metric in ("ssim", "wmse", "iou"):
                    vals = []
                    for v in variants:
                        c = v["conditions"].get(cond)
                        if c is not None:
                            vals.append((c[metric]["mean"][h - 1], c[metric]["std"][h - 1]))
                    ours[metric + suffix] = _cell(vals) if vals else (math.nan, None)
            ours["bandwidth"] = _cell([(v.get("bandwidth_MBps"), None) for v in variants])
            ours["fps"] = _cell([(v.get("fps"), v.get("fps_std")) for v in variants])
            method, coop = METHOD_NAMES.get(key, ("Ours", f"{key[0]} ({key[1]})"))
            table.append(
                {
                    "method": method,
                    "cooperation": coop,
                    "fusion": key[0],
                    "aggregate": key[1],
                    "horizon": h,
                    "seeds": len(variants),
                    "ours": ours,
                    "paper": TABLE1.get(key, {}).get(h, {}),
                }
            )
    return table


def _fmt(value: tuple[float, float | None] | None, digits: int = 2) -> str:
    if value is None or value[0] is None or math.isnan(value[0]):
        return "–"
    mean, std = value
    if std is None or std == 0:
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _digits(col: str) -> int:
    return 1 if col == "fps" else (3 if col == "bandwidth" else 2)


def markdown(table: list[dict]) -> str:
    head = ["Method", "Cooperation", "Horizon"]
    for _col, name in COLUMNS:
        head += [name, f"{name.split(' ↑')[0].split(' ↓')[0]} (paper)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table:
        cells = [r["method"], r["cooperation"], str(r["horizon"])]
        for col, _ in COLUMNS:
            cells += [
                _fmt(r["ours"].get(col), _digits(col)),
                _fmt(r["paper"].get(col), _digits(col)),
            ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_text(table: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    head = ["method", "cooperation", "fusion", "aggregate", "horizon", "seeds"]
    for col, _ in COLUMNS:
        head += [col, f"{col}_std", f"{col}_paper"]
    writer.writerow(head)
    for r in table:
        row = [r["method"], r["cooperation"], r["fusion"], r["aggregate"], r["horizon"], r["seeds"]]
        for col, _ in COLUMNS:
            mean, std = r["ours"].get(col, (math.nan, None))
            paper = r["paper"].get(col, (None, None))[0]
            row += [
                f"{mean:.6g}",
                "" if std is None else f"{std:.6g}",
                "" if paper is None else paper,
            ]
        writer.writerow(row)
    return buf.getvalue()


def latex(table: list[dict]) -> str:
    cols = ["ssim", "ssim_delay", "wmse", "wmse_delay", "iou", "iou_delay", "bandwidth", "fps"]
    names = ["SSIM", "SSIM 200ms", "WMSE", "WMSE 200ms", "IoU", "IoU 200ms", "MB/s", "FPS"]
    lines = [
        r"\begin{tabular}{ll c " + "c" * len(cols) + "}",
        r"\toprule",
        "Method & Cooperation & $h$ & " + " & ".join(names) + r" \\",
        r"\midrule",
    ]
    for r in table:
        cells = [r["method"], r["cooperation"], str(r["horizon"])]
        for col in cols:
            ours = _fmt(r["ours"].get(col), _digits(col)).replace("±", r"$\pm$")
            paper = r["paper"].get(col)
            cells.append(ours + (f" ({_fmt(paper, _digits(col))})" if paper else ""))
        lines.append(" & ".join(cells).replace("–", "--") + r" \\")
    lines += [
        r"\bottomrule",
        r"\end{tabular}",
        "% ours (paper); paper figures from the CoopUQ paper's Table I",
    ]
    return "\n".join(lines) + "\n"


def write_table1(sweep_dir: Path) -> list[Path]:
    """Write table1.{md,csv,tex} into `sweep_dir`; returns the paths (empty if no jobs)."""
    sweep_dir = Path(sweep_dir)
    jobs = collect(sweep_dir)
    if not jobs:
        return []
    try:
        table = rows(jobs)
    except (KeyError, TypeError, IndexError) as err:
        raise ValueError(
            f"{sweep_dir}: a predict job's metrics.json has an unexpected layout "
            f"({type(err).__name__}: {err})"
        ) from None
    paths = []
    for name, text in (
        ("table1.md", markdown(table)),
        ("table1.csv", csv_text(table)),
        ("table1.tex", latex(table)),
    ):
        paths.append(write_text_atomic(sweep_dir / name, text, owner="report"))
    return paths
