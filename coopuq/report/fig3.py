"""Fig. 3: success and collision rates of every method in distribution and out of it.

One panel per rate (SR; CR, any collision), one group of bars per method in Table II's order,
one bar per scenario: the in-distribution `test` beside the three OOD scenarios (unseen
layouts, denser crowds, rushing pedestrians). A bar is the rate pooled over the method's
training seeds (count / n over all their robot-episodes), its error bar the Wilson 95 %
interval of that count (`coopuq.report.table2.merge`); a zero rate is a coloured base line
with "0", a scenario the method did not run says "not run". Markers are the paper's values
where it gives them (`coopuq.report.paper.FIG3`), each kind its own: Table II for `test`
(filled diamonds; CR = obs + npc + robot), a value its text states (open diamonds), an SR its
text gives as a relative drop from Table II (triangles, the drop printed beside them);
out of distribution the paper prints no numbers under its Fig. 3, so only what its text
states: CoopUQ's SR 0.87 in unseen layouts; in denser crowds the relative SR drops of 7.7 %
(CoopUQ: 0.91 → 0.84) and 24 % (the no-cooperation CMARL with uncertainty: 0.75 → 0.57) and
the CRs 0.13 (CoopUQ) and 0.22 (early CMARL with uncertainty); with rushing pedestrians
CoopUQ's 3.3 % drop (0.91 → 0.88).

The PNG is the same bytes for the same metrics (Agg, no date or version in its metadata).
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from pathlib import Path

from coopuq.io import atomic_write
from coopuq.report.paper import FIG3, FIG3_SR_DROPS
from coopuq.report.table2 import SCENARIOS, collect, rows

SCENARIO_NAMES = {
    "test": "in distribution (test)",
    "unseen_layouts": "unseen layouts",
    "dense_crowd": "denser crowd (12–15 pedestrians)",
    "rushing": "rushing pedestrians (up to 2 m/s)",
}
SCENARIO_COLORS = {
    "test": "#4c72b0",
    "unseen_layouts": "#dd8452",
    "dense_crowd": "#55a868",
    "rushing": "#c44e52",
}
PANELS = (
    ("SR", "Success rate (SR, higher is better)"),
    ("CR", "Collision rate (CR: obstacle, pedestrian or robot; lower is better)"),
)
BAR_WIDTH = 0.2
FILE_NAME = "fig3.png"


def _label(r: dict) -> str:
    coop = "no cooperation" if r["cooperation"] == "No" else f"{r['cooperation'].lower()} fusion"
    return "\n".join(textwrap.wrap(r["name"], 16)) + f"\n[{coop}]"


def _bar(r: dict, scenario: str, metric: str) -> tuple[float, float, float] | None:
    """(pooled rate, its distance to the Wilson interval's low and high ends), or None."""
    merged = r["scenarios"].get(scenario, {}).get("metrics", {}).get(metric)
    if merged is None or merged["pooled"] is None:
        return None
    rate, (lo, hi) = merged["pooled"], merged["ci95"]
    return rate, rate - lo, hi - rate


def _footer(table: list[dict], scenarios: list[str]) -> str:
    seeds = sorted({len(s["seeds"]) for r in table for s in r["scenarios"].values()})
    seeds_text = " or ".join(map(str, seeds))
    episodes = sorted(
        {e for r in table for s in r["scenarios"].values() for e in s["episodes"] if e}
    )
    missing = [SCENARIO_NAMES[s] for s in SCENARIOS if s not in scenarios]
    text = (
        f"Ours: {', '.join(map(str, episodes)) or 'unrecorded'} episodes per scenario and "
        f"seed, {seeds_text} training seed(s) per method, pooled. The paper prints no numbers "
        "under its Fig. 3: in distribution its markers are Table II's (CR = obstacle + "
        "pedestrian + robot); out of distribution only what its text states, a value or an SR "
        "drop relative to Table II (the triangles, with the drop beside them)."
    )
    if missing:
        text += f" Not run by any method: {', '.join(missing)}."
    return text


PAPER_MARKS = {  # how a paper value was obtained -> its marker style
    "table": {"marker": "D", "color": "black", "mec": "white", "mew": 0.6, "ms": 5},
    "stated": {"marker": "D", "color": "white", "mec": "black", "mew": 1.2, "ms": 5},
    "dropped": {"marker": "v", "color": "black", "mec": "white", "mew": 0.6, "ms": 7},
}
PAPER_LABELS = {
    "table": "paper, Table II (in distribution)",
    "stated": "paper's text, a stated value",
    "dropped": "paper's text: Table II's SR less a stated relative drop",
}


def _paper_mark(method: tuple[str, str], scenario: str, metric: str) -> str:
    if scenario == "test":
        return "table"
    if metric == "SR" and scenario in FIG3_SR_DROPS.get(method, {}):
        return "dropped"
    return "stated"


def _draw_bar(ax, x: float, rate: float, below: float, above: float, color: str) -> None:
    ax.bar(x, rate, BAR_WIDTH, color=color)
    ax.errorbar(
        x, rate, yerr=[[max(below, 0.0)], [max(above, 0.0)]], fmt="none", ecolor="black",
        elinewidth=0.8, capsize=2,
    )  # fmt: skip
    if rate == 0.0:  # a zero-height bar: a coloured base and its value, unlike a missing one
        half = BAR_WIDTH / 2
        ax.plot([x - half, x + half], [0.0, 0.0], color=color, lw=4, solid_capstyle="butt")
        ax.text(x, above + 0.015, "0", ha="center", va="bottom", fontsize=7, color=color)


def _draw_missing(ax, x: float) -> None:
    ax.text(x, 0.02, "not run", ha="center", va="bottom", rotation=90, fontsize=6.5, color="0.45")


def _draw_paper(ax, x: float, value: float, how: str, drop: float | None) -> None:
    ax.plot(x, value, ls="none", **PAPER_MARKS[how])
    if drop is not None:
        ax.annotate(
            f"−{100 * drop:.3g} %", (x, value), xytext=(0, 6), textcoords="offset points",
            ha="center", va="bottom", fontsize=6.5,
        )  # fmt: skip


def _fit_between_legend_and_footer(fig, legend, footer) -> None:
    """Lay the panels out in the band the legend and the footer leave, then raise the top
    panel until its title meets the legend: tight_layout's padding left an empty band."""
    fig.canvas.draw()
    to_figure = fig.transFigure.inverted()
    legend_box = legend.get_window_extent().transformed(to_figure)
    footer_box = footer.get_window_extent().transformed(to_figure)
    fig.tight_layout(rect=(0, footer_box.y1 + 0.005, 1, legend_box.y0 - 0.005))
    renderer = fig.canvas.get_renderer()
    top = fig.axes[0].get_tightbbox(renderer).transformed(to_figure).y1
    gap = legend_box.y0 - 0.01 - top
    if gap > 0:
        fig.subplots_adjust(top=fig.subplotpars.top + gap)


def fig3_figure(table: list[dict]):
    """The figure (matplotlib, Agg) of the merged rows of `coopuq.report.table2.rows`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    scenarios = [s for s in SCENARIOS if any(s in r["scenarios"] for r in table)]
    width = max(7.0, 1.25 * len(table) + 2.0)
    fig, axes = plt.subplots(2, 1, figsize=(width, 8.0), sharex=True)
    offsets = {s: (k - (len(scenarios) - 1) / 2) * BAR_WIDTH for k, s in enumerate(scenarios)}
    used = set()
    for ax, (metric, title) in zip(axes, PANELS, strict=True):
        for x, r in enumerate(table):
            key = (r["method"], r["fusion"])
            paper = FIG3.get(key, {})
            for s in scenarios:
                bar = _bar(r, s, metric)
                if bar is None:
                    _draw_missing(ax, x + offsets[s])
                else:
                    _draw_bar(ax, x + offsets[s], *bar, SCENARIO_COLORS[s])
                value = paper.get(s, {}).get(metric)
                if value is not None:
                    how = _paper_mark(key, s, metric)
                    drop = FIG3_SR_DROPS.get(key, {}).get(s) if how == "dropped" else None
                    _draw_paper(ax, x + offsets[s], value, how, drop)
                    used.add(how)
        ax.set_title(title, fontsize=11)
        ax.set_ylabel(f"{metric} (fraction of robot-episodes)")
        ax.set_ylim(0.0, 1.1)
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    axes[-1].set_xlim(-0.5, len(table) - 0.5)  # room for every bar slot, "not run" included
    axes[-1].set_xticks(range(len(table)), [_label(r) for r in table], fontsize=8)
    axes[-1].set_xlabel("Method [cooperation]")
    handles = [Patch(color=SCENARIO_COLORS[s], label=SCENARIO_NAMES[s]) for s in scenarios]
    handles.append(Line2D([], [], color="black", label="ours: 95 % Wilson interval"))
    handles += [
        Line2D([], [], ls="none", label=PAPER_LABELS[how], **PAPER_MARKS[how])
        for how in PAPER_MARKS
        if how in used
    ]
    fig.suptitle(
        "Fig. 3 — navigation in and out of distribution (bars: ours; markers: the paper)",
        fontsize=12,
        y=0.99,
    )
    legend = fig.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=2, fontsize=8.5,
        frameon=False,
    )  # fmt: skip
    footer = fig.text(
        0.5, 0.005, textwrap.fill(_footer(table, scenarios), int(width * 15)),
        ha="center", va="bottom", fontsize=7.5,
    )  # fmt: skip
    _fit_between_legend_and_footer(fig, legend, footer)
    return fig


def write_fig3(sweep_dir: Path, skipped: Callable[[str], None] = print) -> Path | None:
    """fig3.png in `sweep_dir` from its navigate jobs; None when none ran a Fig. 3 scenario.
    `skipped` gets one line per navigate job left out (`coopuq.report.table2.collect`)."""
    table = [
        r for r in rows(collect(sweep_dir, skipped)) if any(s in r["scenarios"] for s in SCENARIOS)
    ]
    if not table:
        return None
    fig = fig3_figure(table)
    out = Path(sweep_dir) / FILE_NAME
    with atomic_write(out, owner="report") as tmp:
        fig.savefig(tmp, dpi=100, format="png", metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return out
