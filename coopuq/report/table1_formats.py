"""Table I rows (`coopuq.report.table1.rows`) as Markdown, CSV and LaTeX.

Markdown and LaTeX put ours and the paper's figure in one cell, `0.86 (0.90)`, for the
columns scored with the paper's metric definitions (the authors' code), and our own
definitions in columns of their own, without paper figures. CSV keeps one value per column
(ours, our std, the paper's) for every metric and condition, so it stays machine-readable.
Oracle scores (true occupancy) get a second, smaller table: a section of the Markdown file,
`latex_oracle` for LaTeX, `oracle_*` columns in the CSV.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass

from coopuq.report import markdown as md
from coopuq.report.table1 import CONDITIONS

# Which of our metric keys computes each metric the paper reports. The paper's figures come
# from the authors' SOGMP_plus/scripts/test.py, whose `validate` scores each horizon step on
# batches of 10 consecutive test windows: SSIM with one global window over the whole batch
# (`ssim_authors`; `ssim_global` is the same formula per map), WMSE with median-frequency
# weights over the batch (`wmse_authors`), IoU at a strict 0.5 per map (`iou_authors`).
PAPER_DEFINITIONS = {"ssim": "ssim_authors", "wmse": "wmse_authors", "iou": "iou_authors"}
OUR_DEFINITIONS = {"ssim": "ssim", "wmse": "wmse", "iou": "iou"}
METRIC_NAMES = {"ssim": ("SSIM", "↑"), "wmse": ("WMSE", "↓"), "iou": ("IoU", "↑")}
OUR_NAMES = {"ssim": "SSIM local", "wmse": "WMSE bal.", "iou": "IoU ours"}
CONDITION_NAMES = {"no_delay": "", "delay": "200 ms", "noise": "noise"}
LABEL_NAMES = {
    "fused_scans": "fused future scans of the ego and every robot active at that step, "
    "in the ego frame at t (the paper's labels)",
    "scans": "the ego's own future scans",
    "world": "true occupancy of the world",
    None: "not recorded in metrics.json",
}
DIGITS = 2
MISSING = "–"


@dataclass(frozen=True)
class Column:
    group: str  # e.g. "SSIM ↑"; LaTeX spans a group over its columns
    sub: str  # e.g. "200 ms"; "" for the plain (no delay) column
    cell: Callable[[dict], str]

    @property
    def header(self) -> str:
        name, _, arrow = self.group.rpartition(" ")
        return f"{name} {self.sub} {arrow}" if self.sub else self.group


def _valid(value: float | None) -> bool:
    return value is not None and not math.isnan(value)


def ours_text(cell: tuple[float, float | None] | None, digits: int = DIGITS) -> str:
    """`0.65` or, where the std (over seeds) shows at this precision, `0.65 ± 0.07`."""
    if cell is None or not _valid(cell[0]):
        return MISSING
    mean, std = cell
    if _valid(std) and round(std, digits) != 0:
        return f"{mean:.{digits}f} ± {std:.{digits}f}"
    return f"{mean:.{digits}f}"


def compact(
    ours: tuple[float, float | None] | None, paper, digits: int = DIGITS, paper_digits: int = 2
) -> str:
    """`ours (paper)`, the paper's figure at its own precision; just ours where it has none."""
    text = ours_text(ours, digits)
    if paper is None or not _valid(paper[0]):
        return text
    return f"{text} ({paper[0]:.{paper_digits}f})"


def fps_text(row: dict) -> str:
    """`72.1 [65.0–77.3] (79.6)`: the median over repeats, their [min–max], the paper's."""
    value, lo, hi = row["fps"]
    if not _valid(value):
        text = MISSING
    elif lo is None:
        text = f"{value:.1f}"
    else:
        text = f"{value:.1f} [{lo:.1f}–{hi:.1f}]"
    paper = row["paper"].get("fps")
    return text if paper is None else f"{text} ({paper[0]:.1f})"


def _paper_cell(base: str, cond: str) -> Callable[[dict], str]:
    key = PAPER_DEFINITIONS[base]
    return lambda r: compact(r["ours"].get(cond, {}).get(key), r["paper"].get(cond, {}).get(base))


def _own_cell(block: str, base: str, cond: str | None = None) -> Callable[[dict], str]:
    def cell(r: dict) -> str:
        scores = r[block] if cond is None else r[block].get(cond, {})
        return ours_text(scores.get(base))

    return cell


def main_columns() -> list[Column]:
    """Paper-definition metrics under every condition, bandwidth, FPS, then ours (no delay)."""
    cols = [
        Column(" ".join(METRIC_NAMES[b]), CONDITION_NAMES[c], _paper_cell(b, c))
        for b in METRIC_NAMES
        for c in CONDITIONS
    ]
    cols += [
        Column("MB/s ↓", "", lambda r: compact(r["bandwidth"], r["paper"].get("bandwidth"), 3)),
        Column("FPS ↑", "", fps_text),
    ]
    cols += [
        Column(f"{OUR_NAMES[b]} {METRIC_NAMES[b][1]}", "", _own_cell("ours", k, "no_delay"))
        for b, k in OUR_DEFINITIONS.items()
    ]
    return cols


def oracle_columns() -> list[Column]:
    """The same metrics scored on true occupancy (no delay, no paper figures)."""
    cols = [
        Column(" ".join(METRIC_NAMES[b]), "", _own_cell("oracle", k))
        for b, k in PAPER_DEFINITIONS.items()
    ]
    cols += [
        Column(f"{OUR_NAMES[b]} {METRIC_NAMES[b][1]}", "", _own_cell("oracle", k))
        for b, k in OUR_DEFINITIONS.items()
    ]
    return cols


LEAD = ("Method", "Cooperation", "h")


def _lead(r: dict) -> list[str]:
    return [r["method"], r["cooperation"], str(r["horizon"])]


def _md_table(table: list[dict], cols: list[Column]) -> list[str]:
    head = [*LEAD, *(c.header for c in cols)]
    return md.table(head, [[*_lead(r), *(c.cell(r) for c in cols)] for r in table])


SMOKE_NOTE = " (sized for tests: its figures check that the pipeline runs, they are not results)"


def scale_text(scales: list[str]) -> str:
    text = md.listed(scales, lambda s: f"`{s}`", "not recorded")
    return text + (SMOKE_NOTE if "smoke" in scales else "")


def header(setup: dict) -> list[str]:
    """The lines above the table: scale, training budget, test size, the FPS hardware."""
    steps = md.listed(setup["steps"], md.count)
    batch = md.listed(setup["batch_sizes"], md.count, "an unrecorded number of")
    windows = md.listed(setup["windows"], md.count)
    return [
        f"**Table I** at scale {scale_text(setup['scales'])}.",
        "",
        f"- Budget: each predictor trained for {steps} steps of {batch} windows; scored on up "
        f"to {windows} test windows per condition and evaluation seed.",
        f"- FPS measured on: {md.listed(setup['machines'])}.",
        "",
    ]


def _one(values: set, describe: Callable, several: str) -> str:
    return describe(next(iter(values))) if len(values) == 1 else several


def legend(table: list[dict]) -> list[str]:
    """The lines under the Markdown table: cell format, labels, metric definitions."""
    labels = {r["labels"] for r in table}
    decoders = {r["decoder"] for r in table} - {None}
    label_text = _one(
        labels,
        lambda k: LABEL_NAMES[None] if k is None else f"`{k}`, {LABEL_NAMES.get(k, '')}",
        "they differ between jobs, named in brackets in each row",
    )
    lines = [
        "- Cells: **ours (paper)**; ours is the mean over evaluation seeds (± their std where "
        "it shows at this precision), the paper's figure from its Table I (its text for early "
        f"fusion at h = 5); {MISSING} not measured or not applicable. h: the horizon step.",
        f"- Labels: {label_text}.",
        "- Paper's definitions (the authors' code, each horizon step scored on batches of 10 "
        "consecutive test windows): SSIM with one global window over the batch "
        "(`ssim_authors`), WMSE with median-frequency class weights over the batch "
        "(`wmse_authors`), IoU at a strict 0.5 per map, an empty union scoring 0 "
        "(`iou_authors`).",
        "- Our definitions (no delay; every condition in table1.csv): SSIM local = "
        "scikit-image's 7×7 windows per map (`ssim`), WMSE bal. = class-balanced per map "
        "(`wmse`), IoU ours = cells ≥ 0.5, maps with an empty union left out (`iou`).",
        "- 200 ms: the neighbours' data 2 steps old; noise: localisation noise on the shared "
        "poses. MB/s: what one robot sends at 10 Hz. FPS: whole cooperative forecasts per "
        "second, one window at a time, the median over timed repeats after a warm-up "
        "[their min–max] (a job without `fps_spread` recorded the mean of its repeats).",
    ]
    if decoders:
        decoder_text = _one(decoders, lambda d: f"{d} (every model)", "named in each row")
        lines.append(f"- Decoder: {decoder_text}.")
    if any(r["fusion"] == "persistence" for r in table):
        lines.append(
            "- Persistence: no model, the last observed grid held over the horizon (the "
            "standard baseline of video prediction), to be beaten by every trained row."
        )
    return lines


def markdown(table: list[dict], setup: dict | None = None) -> str:
    """table1.md: `header` (where `setup`, `coopuq.report.table1.setup`, is given), the
    padded table, its legend and the oracle section."""
    top = header(setup) if setup is not None else []
    lines = [*top, *_md_table(table, main_columns()), "", *legend(table)]
    scored = [r for r in table if r["oracle"]]
    if scored:
        lines += [
            "",
            "Scored on true occupancy (oracle labels), no delay:",
            "",
            *_md_table(scored, oracle_columns()),
            "",
            f"- The same metrics against the world's true occupancy (obstacle interiors and "
            f"occluded cells included) instead of the labels above; no paper figures "
            f"exist for it. {MISSING}: not measured.",
        ]
    return "\n".join(lines) + "\n"


def _metric_names(table: list[dict]) -> list[str]:
    seen: dict[str, None] = {}
    for r in table:
        for block in (*r["ours"].values(), r["oracle"]):
            seen.update(dict.fromkeys(block))
    return list(seen)


def _num(value: float | None) -> str:
    return f"{value:.6g}" if _valid(value) else ""


def csv_text(table: list[dict]) -> str:
    """One row per table row; per metric and condition `<metric>_<condition>` (ours),
    `..._std` and, for the paper's definitions, `..._paper`; `oracle_<metric>` (and `_std`);
    bandwidth and FPS with the paper's. Empty: not measured."""
    metrics = _metric_names(table)
    paper_of = {key: base for base, key in PAPER_DEFINITIONS.items()}
    head = ["method", "cooperation", "fusion", "aggregate", "decoder", "labels", "horizon"]
    head.append("seeds")
    for cond in CONDITIONS:
        for m in metrics:
            head += [f"{m}_{cond}", f"{m}_{cond}_std"]
            head += [f"{m}_{cond}_paper"] if m in paper_of else []
    for m in metrics:
        head += [f"oracle_{m}", f"oracle_{m}_std"]
    head += ["bandwidth_MBps", "bandwidth_MBps_paper", "fps", "fps_min", "fps_max", "fps_paper"]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(head)
    for r in table:
        row = [r["method"], r["cooperation"], r["fusion"], r["aggregate"]]
        row += [r["decoder"] or "", r["labels"] or "", r["horizon"], r["seeds"]]
        for cond in CONDITIONS:
            for m in metrics:
                mean, std = r["ours"].get(cond, {}).get(m, (None, None))
                row += [_num(mean), _num(std)]
                if m in paper_of:
                    paper = r["paper"].get(cond, {}).get(paper_of[m])
                    row.append(_num(paper[0]) if paper else "")
        for m in metrics:
            mean, std = r["oracle"].get(m, (None, None))
            row += [_num(mean), _num(std)]
        paper_bw, paper_fps = r["paper"].get("bandwidth"), r["paper"].get("fps")
        row += [_num(r["bandwidth"][0]), _num(paper_bw[0]) if paper_bw else ""]
        row += [_num(v) for v in r["fps"]]
        row.append(_num(paper_fps[0]) if paper_fps else "")
        writer.writerow(row)
    return buf.getvalue()


_TEX = {"±": r"$\pm$", "–": "--", "↑": r"$\uparrow$", "↓": r"$\downarrow$", "≥": r"$\geq$"}
_TEX_SPECIAL = {"&": r"\&", "%": r"\%", "_": r"\_", "#": r"\#", "$": r"\$"}


def _tex(text: str) -> str:
    out = "".join(_TEX_SPECIAL.get(ch, ch) for ch in text)
    for plain, tex in _TEX.items():
        out = out.replace(plain, tex)
    return out


def _latex_table(table: list[dict], cols: list[Column], notes: list[str]) -> str:
    """A booktabs tabular: column groups spanned by \\multicolumn, sub-headers below."""
    groups: list[tuple[str, int]] = []
    for c in cols:
        if groups and groups[-1][0] == c.group and c.sub:
            groups[-1] = (c.group, groups[-1][1] + 1)
        else:
            groups.append((c.group, 1))
    top = [*LEAD[:2], "$h$"]
    rules, start = [], len(LEAD) + 1
    for group, n in groups:
        top.append(_tex(group) if n == 1 else rf"\multicolumn{{{n}}}{{c}}{{{_tex(group)}}}")
        if n > 1:
            rules.append(rf"\cmidrule(lr){{{start}-{start + n - 1}}}")
        start += n
    lines = [
        r"\begin{tabular}{ll c " + "c" * len(cols) + "}",
        r"\toprule",
        " & ".join(top) + r" \\",
    ]
    if rules:
        spanned = {g for g, n in groups if n > 1}
        subs = ["", "", ""] + [
            (_tex(c.sub) if c.sub else "no delay") if c.group in spanned else "" for c in cols
        ]
        lines += ["".join(rules), " & ".join(subs) + r" \\"]
    lines.append(r"\midrule")
    for r in table:
        lines.append(" & ".join(_tex(x) for x in (*_lead(r), *(c.cell(r) for c in cols))) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", *(f"% {n}" for n in notes)]
    return "\n".join(lines) + "\n"


def latex(table: list[dict]) -> str:
    return _latex_table(table, main_columns(), [line.lstrip("- ") for line in legend(table)])


def latex_oracle(table: list[dict]) -> str:
    notes = ["scored on true occupancy (oracle labels), no delay; no paper figures exist"]
    return _latex_table([r for r in table if r["oracle"]], oracle_columns(), notes)
