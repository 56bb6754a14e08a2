"""Fig. 3: success and collision rates of every method in distribution and out of it.

One panel per rate (SR; CR, any collision), one group of bars per method in Table II's order,
one bar per scenario: the in-distribution `test` beside the three OOD scenarios (unseen
layouts, denser crowds, rushing pedestrians). A bar is the rate pooled over the method's
training seeds (count / n over all their robot-episodes), its error bar the Wilson 95 %
interval of that count (`coopuq.report.table2.merge`). Black diamonds are the paper's values
where it gives them (`coopuq.report.paper.FIG3`): Table II for `test` (CR = obs + npc + robot);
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
from coopuq.report.paper import FIG3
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
        f"seed, {seeds_text} training seed(s) per method, pooled. Paper: "
        "Table II in distribution; out of distribution only the values its text states "
        "(relative drops applied to Table II; coopuq/report/fig3.py)."
    )
    if missing:
        text += f" Not run: {', '.join(missing)}."
    return text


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
    for ax, (metric, title) in zip(axes, PANELS, strict=True):
        for x, r in enumerate(table):
            paper = FIG3.get((r["method"], r["fusion"]), {})
            for s in scenarios:
                bar = _bar(r, s, metric)
                if bar is not None:
                    rate, below, above = bar
                    below, above = max(below, 0.0), max(above, 0.0)  # rounding at 0 and 1
                    ax.bar(x + offsets[s], rate, BAR_WIDTH, color=SCENARIO_COLORS[s])
                    ax.errorbar(
                        x + offsets[s], rate, yerr=[[below], [above]], fmt="none",
                        ecolor="black", elinewidth=0.8, capsize=2,
                    )  # fmt: skip
                value = paper.get(s, {}).get(metric)
                if value is not None:
                    ax.plot(x + offsets[s], value, "D", color="black", ms=5, mec="white", mew=0.6)
        ax.set_title(title, fontsize=11)
        ax.set_ylabel(f"{metric} (fraction of robot-episodes)")
        ax.set_ylim(0.0, 1.05)
        ax.grid(axis="y", alpha=0.3)
        ax.set_axisbelow(True)
    axes[-1].set_xticks(range(len(table)), [_label(r) for r in table], fontsize=8)
    axes[-1].set_xlabel("Method [cooperation]")
    handles = [Patch(color=SCENARIO_COLORS[s], label=SCENARIO_NAMES[s]) for s in scenarios]
    handles += [
        Line2D([], [], color="black", label="ours: 95 % Wilson interval"),
        Line2D([], [], ls="none", marker="D", color="black", mec="white", label="paper"),
    ]
    fig.suptitle(
        "Fig. 3 — navigation in and out of distribution (bars: ours; diamonds: the paper)",
        fontsize=12,
        y=0.99,
    )
    fig.legend(
        handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=3, fontsize=9,
        frameon=False,
    )  # fmt: skip
    footer = textwrap.fill(_footer(table, scenarios), int(width * 17))
    fig.text(0.5, 0.005, footer, ha="center", va="bottom", fontsize=7.5)
    fig.tight_layout(rect=(0, 0.05, 1, 0.89))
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
