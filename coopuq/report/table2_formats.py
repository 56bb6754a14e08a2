"""Table II rows (`coopuq.report.table2.rows`, scenario `test`) as Markdown, CSV and LaTeX.

Markdown and LaTeX put ours and the paper's figure in one cell, `0.41 ± 0.03 (0.39 ± 0.05)`,
for the paper's eight columns; Markdown adds the metrics of the authors' later version (ITR,
SD) and the authors' own AA, which have no paper figures, and starts with the scale and the
training and evaluation budget behind the figures. CSV
keeps one value per column (ours, our std, the paper's and its std, and for every rate the
counts pooled over seeds with their Wilson 95 % interval), so it stays machine-readable.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass

from coopuq.report import markdown as md
from coopuq.report.table1_formats import MISSING, _num, ours_text, scale_text
from coopuq.report.table1_formats import _tex as _tex1
from coopuq.report.table2 import METRICS, RATES, SCENARIO

DIGITS = 2


@dataclass(frozen=True)
class Column:
    metric: str
    header: str  # Markdown's header
    group: str  # LaTeX's spanning header ("CR ↓" over obs, npc, robot); "" for none
    sub: str  # LaTeX's header under the group, or the column's own header


PAPER_COLUMNS = [
    Column("SR", "SR ↑", "", "SR ↑"),
    Column("CR_obs", "CR obs ↓", "CR ↓", "Obs"),
    Column("CR_npc", "CR npc ↓", "CR ↓", "NPC"),
    Column("CR_robot", "CR robot ↓", "CR ↓", "Robot"),
    Column("TR", "TR ↓", "", "TR ↓"),
    Column("NT", "NT (s) ↓", "", "NT (s) ↓"),
    Column("PL", "PL (m) ↓", "", "PL (m) ↓"),
    Column("AA", "AA (m/s²) ↓", "", "AA (m/s²) ↓"),
]
EXTRA_COLUMNS = [
    Column("ITR", "ITR ↓", "", "ITR ↓"),
    Column("SD", "SD (m) ↑", "", "SD (m) ↑"),
    Column("AA_authors", "AA authors (m/s) ↓", "", "AA authors (m/s) ↓"),
]
LEAD = ("Method", "Coop.", "Seeds")


def _tex(text: str) -> str:
    return _tex1(text).replace("²", r"$^2$")


def _test(r: dict) -> dict:
    return r["scenarios"][SCENARIO]


def cell(r: dict, metric: str) -> str:
    """`ours (paper)`: ours (mean ± std) and, where the paper has the figure, the paper's."""
    merged = _test(r)["metrics"].get(metric)
    ours = ours_text(None if merged is None else (merged["mean"], merged["std"]), DIGITS)
    paper = r["paper"].get(metric)
    return ours if paper is None else f"{ours} ({ours_text(paper, DIGITS)})"


def _lead(r: dict) -> list[str]:
    return [r["name"], r["cooperation"], str(len(_test(r)["seeds"]))]


def _distinct(values) -> list:
    return sorted({v for v in values if v is not None})


def _listed(values: list, unit: str = "") -> str:
    return ", ".join(f"{v:g}{unit}" for v in values) if values else "not recorded"


def legend(table: list[dict]) -> list[str]:
    """The lines under the Markdown table (and the LaTeX comments): what a cell holds, what ±
    is across, the episodes and seeds, the metrics, the privileged rows."""
    tests = [_test(r) for r in table]
    episodes = _distinct(e for t in tests for e in t["episodes"])
    eval_seeds = _distinct(s for t in tests for s in t["eval_seeds"])
    spreads = {t["spread"] for t in tests}
    spread = {
        frozenset({"seeds"}): "the sample std across training seeds (every row has ≥ 2)",
        frozenset({"robots"}): "the std across the three robots, as the paper's (one seed per row)",
    }.get(
        frozenset(spreads),
        "the sample std across training seeds where Seeds ≥ 2, else the std across the "
        "three robots (as the paper's)",
    )
    space = _distinct(s for r in table for s in r["personal_space"])
    lines = [
        "- Cells: **ours (paper)**; ours is the mean over training seeds of each seed's mean "
        f"over robots × episodes, ± {spread}; the paper's figure ± its std across robots "
        f"(Table II: 1,000 test episodes × 3 seeds). {MISSING}: not measured (NT, PL without "
        "a success, SD without an intrusion) or not in the paper.",
        f"- Test scenario (in distribution): {_listed(episodes)} episodes per training seed, "
        f"evaluation seed {_listed(eval_seeds)} (the same episodes for every method); Seeds: "
        "the training seeds merged in the row. Per row in table2.csv, with the Wilson 95 % "
        "interval of every rate over the episodes of all its seeds.",
        "- SR success, CR collision with a static obstacle (obs), a pedestrian (npc) or another "
        "robot, TR timeout: rates over robots × episodes. NT navigation time and PL path "
        "length over successful robots only; AA the mean |Δv| / Δt over all robots.",
        "- Beyond the paper's columns: ITR the fraction of a robot's steps with a pedestrian "
        f"within the personal space ({_listed(space, ' m')} of clearance, surface to surface), "
        "SD the mean clearance during those steps (the authors' later version), AA authors "
        "the authors' per-episode Σ|Δspeed| (their code).",
    ]
    if any(r["privileged"] for r in table):
        lines.append(
            "- Privileged: reads the pedestrians' true positions and velocities (CrowdNav's "
            "ORCA robot), an upper reference, not a competitor; not in the paper."
        )
    return lines


PAPER_BUDGET = "1.5 M"  # environment steps per policy (the authors' code: authors_code_facts.md)
PAPER_EPISODES = "1,000 episodes × 3 seeds"
SCENARIO_STEPS = "each scenario's own length, 400 steps (40 s)"


def _steps(n: int) -> str:
    return f"{md.count(n)} steps ({n / 10:g} s)"


def header(table: list[dict]) -> list[str]:
    """The lines above the table: scale, the policies' training budget, the evaluation."""
    scales = sorted({s for r in table for s in r["scales"]})
    learned = [r for r in table if r["method"] not in ("navmesh", "orca")]
    budgets = sorted({b for r in learned for b in r["policy_env_steps"]})
    if not learned:
        trained = "no learned policy in this table"
    else:
        trained = (
            f"learned policies trained for {md.listed(budgets, md.count)} environment steps "
            f"(the authors' code: {PAPER_BUDGET})"
        )
    episodes = sorted({e for r in table for e in _test(r)["episodes"] if e is not None})
    lengths = sorted({m for r in table for m in r["max_steps"]})
    length = md.listed(lengths, _steps, SCENARIO_STEPS)
    return [
        f"**Table II** (the test scenario, in distribution) at scale {scale_text(scales)}.",
        "",
        f"- Budget: {trained}; each evaluated on {md.listed(episodes, md.count)} episodes of "
        f"{length} per training seed (the paper: {PAPER_EPISODES}).",
        *_training_lines(learned),
        "",
    ]


TEACHERS = {"orca": "the privileged ORCA robot", "navmesh": "the NavMesh robot"}


def _training_lines(learned: list[dict]) -> list[str]:
    """Which learned rows started from a teacher (DAgger before RL) and which are shipped."""
    out = []
    known = [r for r in learned if r["warm_start"]]
    taught = {t for r in known for t in r["warm_start"]} - {"none"}
    if known:
        if len(known) == len(learned) and len({tuple(r["warm_start"]) for r in known}) == 1:
            (teacher,) = known[0]["warm_start"]
            which = "every learned row"
        else:
            teacher = None
            which = "; ".join(f"{r['name']} {'/'.join(r['warm_start'])}" for r in known)
        if not taught:
            out.append(f"- Warm start: none ({which} learned by RL from scratch, as the paper).")
        elif teacher is not None:
            out.append(
                f"- Warm start: {which} imitated {TEACHERS.get(teacher, teacher)} (DAgger, "
                f"rl.teacher.name={teacher}) before RL; the paper trains by RL from scratch."
            )
        else:
            out.append(f"- Warm start (rl.teacher.name) per row: {which}.")
    shipped = [n for r in learned for n in r["shipped"]]
    if shipped:
        out.append(
            f"- Shipped policies (coopuq/shipped/, trained by the command in each manifest): "
            f"{', '.join(shipped)}."
        )
    return out


def markdown(table: list[dict]) -> str:
    head = [*LEAD, *(c.header for c in PAPER_COLUMNS), *(c.header for c in EXTRA_COLUMNS)]
    body = [[*_lead(r), *(cell(r, c.metric) for c in (*PAPER_COLUMNS, *EXTRA_COLUMNS))]
            for r in table]  # fmt: skip
    return "\n".join([*header(table), *md.table(head, body), "", *legend(table)]) + "\n"


def _joined(values: list) -> str:
    return ";".join("" if v is None else str(v) for v in values)


CsvField = Callable[[dict], list]


def _metric_fields(metric: str) -> tuple[list[str], CsvField]:
    """The CSV columns of one metric and how a row fills them."""
    head = [metric, f"{metric}_std", f"{metric}_paper", f"{metric}_paper_std"]
    if metric in RATES:
        head += [f"{metric}_count", f"{metric}_n", f"{metric}_ci95_lo", f"{metric}_ci95_hi"]

    def fill(r: dict) -> list:
        m = _test(r)["metrics"].get(metric)
        paper = r["paper"].get(metric, (None, None))
        out = [_num(m and m["mean"]), _num(m and m["std"]), _num(paper[0]), _num(paper[1])]
        if metric in RATES:
            lo, hi = m["ci95"] if m else (None, None)
            out += [m["count"] if m else "", m["n"] if m else "", _num(lo), _num(hi)]
        return out

    return head, fill


def csv_text(table: list[dict]) -> str:
    """One row per table row: names, seeds and episodes (`;` between seeds), what ± is across
    (`spread`), then per metric ours, `_std`, `_paper`, `_paper_std` and, for rates, the
    `_count` and `_n` pooled over seeds with their Wilson `_ci95_lo`, `_ci95_hi`. CR is any
    collision. Empty: not measured."""
    head = ["method", "fusion", "name", "cooperation", "privileged", "seeds", "seed_list"]
    head += ["episodes", "eval_seed", "spread", "personal_space_m"]
    fields = [_metric_fields(m) for m in METRICS]
    for names, _ in fields:
        head += names
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(head)
    for r in table:
        t = _test(r)
        row = [r["method"], r["fusion"], r["name"], r["cooperation"], str(r["privileged"]).lower()]
        row += [len(t["seeds"]), _joined(t["seeds"]), _joined(t["episodes"])]
        row += [_joined(t["eval_seeds"]), t["spread"], _joined(r["personal_space"])]
        for _, fill in fields:
            row += fill(r)
        writer.writerow(row)
    return buf.getvalue()


def latex(table: list[dict]) -> str:
    """A booktabs tabular of the paper's columns, CR spanning obs / NPC / robot as in the
    paper, the privileged rows under a rule of their own, the legend as comments."""
    top, subs = ["Method", "Coop.", "Seeds"], ["", "", ""]
    for c in PAPER_COLUMNS:
        if not c.group:
            top.append(_tex(c.sub))
            subs.append("")
        elif top[-1] != rf"\multicolumn{{3}}{{c}}{{{_tex(c.group)}}}":
            top.append(rf"\multicolumn{{3}}{{c}}{{{_tex(c.group)}}}")
            subs.append(_tex(c.sub))
        else:
            subs.append(_tex(c.sub))
    first = len(LEAD) + 2  # the column (1-based) where CR's group starts
    lines = [
        r"\begin{tabular}{llc " + "c" * len(PAPER_COLUMNS) + "}",
        r"\toprule",
        " & ".join(top) + r" \\",
        rf"\cmidrule(lr){{{first}-{first + 2}}}",
        " & ".join(subs) + r" \\",
        r"\midrule",
    ]
    fair = [r for r in table if not r["privileged"]]
    privileged = [r for r in table if r["privileged"]]
    for group in (fair, privileged):
        if group is privileged and group and fair:
            lines.append(r"\midrule")
        for r in group:
            cells = [*_lead(r), *(cell(r, c.metric) for c in PAPER_COLUMNS)]
            lines.append(" & ".join(_tex(x) for x in cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    lines += [f"% {line.lstrip('- ')}" for line in legend(table)]
    return "\n".join(lines) + "\n"
