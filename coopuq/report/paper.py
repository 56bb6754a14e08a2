"""The paper's reported figures (shared/paper/reference_results.md) and the names of its rows.

`TABLE1`: (cooperation, aggregate) -> horizon -> {condition: {metric: (mean, std)},
"bandwidth": (mean, None), "fps": (mean, std)}, with condition `no_delay` or `delay` (200 ms)
and metric `ssim`, `wmse` or `iou` as the paper reports them (its authors' definitions; the
table picks which of our keys matches each). The table gives the 1-step figures; the text
gives early fusion at 5 steps (SSIM 0.86, IoU 0.69). The paper has no noise condition, no
persistence baseline and no middle fusion.

`TABLE2`: (method, fusion) -> {metric: (mean, std)} for Table II's twelve rows (the columns
`TABLE2_COLUMNS`), parsed once from the table as printed; `TABLE2_NAMES` / `TABLE2_ORDER` its
row names and order, ORCA (ours, not the paper's) beneath. `FIG3`: (method, fusion) ->
scenario -> {"SR", "CR"}, the values behind Fig. 3 that Table II and the text give (how each
is derived: `_fig3_paper`; those derived from a relative drop: `FIG3_SR_DROPS`).
"""

from __future__ import annotations

import re

TABLE1 = {
    ("none", "none"): {
        1: {
            "no_delay": {"ssim": (0.73, 0.00), "wmse": (0.17, 0.00), "iou": (0.55, 0.01)},
            "fps": (79.6, 0.2),
        },
    },
    ("late", "max"): {
        1: {
            "no_delay": {"ssim": (0.86, 0.01), "wmse": (0.09, 0.00), "iou": (0.69, 0.01)},
            "delay": {"ssim": (0.85, 0.01), "wmse": (0.09, 0.01), "iou": (0.67, 0.02)},
            "bandwidth": (0.39, None),
            "fps": (70.7, 0.3),
        },
    },
    ("early", "none"): {
        1: {
            "no_delay": {"ssim": (0.90, 0.00), "wmse": (0.06, 0.00), "iou": (0.75, 0.01)},
            "delay": {"ssim": (0.89, 0.01), "wmse": (0.06, 0.01), "iou": (0.73, 0.01)},
            "bandwidth": (0.02, None),
            "fps": (73.2, 0.3),
        },
        5: {"no_delay": {"ssim": (0.86, None), "iou": (0.69, None)}},
    },
}

# (cooperation, aggregate) -> (method, cooperation strategy), in the order of the table's rows:
# the no-learning baseline first, so a trained row that does not beat it stands out.
METHOD_NAMES = {
    ("persistence", "none"): ("Persistence", "Last own grid held"),
    ("persistence", "early"): ("Persistence", "Last fused grid held"),
    ("persistence", "max"): ("Persistence", "Max of the robots' last grids held"),
    ("none", "none"): ("SOGMP++", "No cooperation"),
    ("late", "max"): ("Ours", "Late fusion (max)"),
    ("late", "uncertainty"): ("Ours", "Late fusion (uncertainty)"),
    ("early", "none"): ("Ours", "Early fusion"),
    ("early", "uncertainty"): ("CoopUQ", "Early + uncertainty fusion"),
    ("middle", "none"): ("Ours", "Middle fusion"),
}
ORDER = list(METHOD_NAMES)

# -- Table II and Fig. 3 -----------------------------------------------------------------

# Table II's rows in the paper's order, (method, fusion) as the navigate job names them ->
# (method, cooperation) as the paper names them; ORCA (not in the paper) beneath.
TABLE2_NAMES = {
    ("navmesh", "none"): ("NavMesh", "No"),
    ("perception", "none"): ("Perception only", "No"),
    ("prediction", "none"): ("Prediction", "No"),
    ("cmarl_uncertainty", "none"): ("CMARL with uncertainty", "No"),
    ("perception", "late"): ("Perception only", "Late"),
    ("prediction", "late"): ("Prediction", "Late"),
    ("cmarl_uncertainty", "late"): ("CMARL with uncertainty", "Late"),
    ("coopuq", "late"): ("CMARL with uncertainty fusion", "Late"),
    ("perception", "early"): ("Perception only", "Early"),
    ("prediction", "early"): ("Prediction", "Early"),
    ("cmarl_uncertainty", "early"): ("CMARL with uncertainty", "Early"),
    ("coopuq", "early"): ("CMARL with uncertainty fusion (CoopUQ)", "Early"),
    ("orca", "none"): ("ORCA (privileged)", "No"),
}
TABLE2_ORDER = list(TABLE2_NAMES)
TABLE2_COLUMNS = ("SR", "CR_obs", "CR_npc", "CR_robot", "TR", "NT", "PL", "AA")

# Table II as printed in the paper (1,000 test episodes x 3 seeds; ± the std across the three
# robots), one line per row of TABLE2_ORDER, columns TABLE2_COLUMNS. reference_results.md
# transcribes the means (and SR's std); the other stds are from the paper's table itself.
_TABLE2_PRINTED = """
0.39 ± 0.05 0.00 ± 0.00 0.41 ± 0.06 0.19 ± 0.04 0.00 ± 0.00 12.20 ± 0.53 13.89 ± 0.62 0.10 ± 0.05
0.44 ± 0.03 0.13 ± 0.02 0.30 ± 0.02 0.11 ± 0.02 0.02 ± 0.01 15.56 ± 0.46 17.89 ± 0.16 0.17 ± 0.04
0.71 ± 0.01 0.12 ± 0.02 0.13 ± 0.01 0.02 ± 0.00 0.01 ± 0.00 14.36 ± 0.38 16.94 ± 0.26 0.14 ± 0.02
0.75 ± 0.02 0.10 ± 0.02 0.10 ± 0.03 0.01 ± 0.00 0.04 ± 0.02 10.82 ± 0.18 13.74 ± 0.16 0.10 ± 0.00
0.47 ± 0.03 0.12 ± 0.02 0.30 ± 0.01 0.09 ± 0.03 0.01 ± 0.01 11.50 ± 0.56 14.70 ± 0.37 0.10 ± 0.03
0.78 ± 0.03 0.08 ± 0.02 0.10 ± 0.02 0.01 ± 0.01 0.02 ± 0.02 9.89 ± 0.18 12.23 ± 0.33 0.09 ± 0.07
0.81 ± 0.03 0.07 ± 0.02 0.09 ± 0.02 0.01 ± 0.01 0.01 ± 0.02 10.93 ± 0.16 13.27 ± 0.36 0.09 ± 0.05
0.88 ± 0.02 0.04 ± 0.01 0.05 ± 0.01 0.00 ± 0.00 0.03 ± 0.02 10.45 ± 0.09 13.09 ± 0.39 0.08 ± 0.02
0.50 ± 0.02 0.10 ± 0.02 0.32 ± 0.02 0.07 ± 0.02 0.01 ± 0.01 12.33 ± 0.56 15.22 ± 0.16 0.11 ± 0.08
0.77 ± 0.02 0.11 ± 0.01 0.06 ± 0.02 0.01 ± 0.01 0.05 ± 0.02 9.94 ± 0.19 12.55 ± 0.33 0.10 ± 0.06
0.83 ± 0.02 0.06 ± 0.01 0.05 ± 0.01 0.00 ± 0.01 0.06 ± 0.02 11.55 ± 0.36 14.30 ± 0.47 0.15 ± 0.05
0.91 ± 0.03 0.04 ± 0.01 0.02 ± 0.01 0.00 ± 0.00 0.03 ± 0.01 9.32 ± 0.15 11.72 ± 0.29 0.07 ± 0.05
"""


def parse_printed_rows(text: str) -> list[dict[str, tuple[float, float]]]:
    """Rows of `a ± b` cells (one line each, columns TABLE2_COLUMNS) as {metric: (a, b)}."""
    out = []
    for line in text.strip().splitlines():
        cells = re.findall(r"(\d+\.\d+) ± (\d+\.\d+)", line)
        if len(cells) != len(TABLE2_COLUMNS):
            raise ValueError(f"a Table II line without {len(TABLE2_COLUMNS)} cells: {line!r}")
        out.append(
            {m: (float(a), float(b)) for m, (a, b) in zip(TABLE2_COLUMNS, cells, strict=True)}
        )
    return out


# (method, fusion) -> {metric: (mean, std)} for the paper's twelve rows (not ORCA).
TABLE2 = dict(zip(TABLE2_ORDER[:12], parse_printed_rows(_TABLE2_PRINTED), strict=True))

OOD_SCENARIOS = ("unseen_layouts", "dense_crowd", "rushing")
COLLISION_KINDS = ("CR_obs", "CR_npc", "CR_robot")  # CR (any collision) is their sum


def _dropped(key: tuple[str, str], relative_drop: float) -> float:
    """Table II's in-distribution SR of `key` lowered by a relative drop (0.077: 7.7 %)."""
    return TABLE2[key]["SR"][0] * (1 - relative_drop)


def _fig3_paper() -> dict[tuple[str, str], dict[str, dict[str, float]]]:
    """(method, fusion) -> scenario -> {"SR", "CR"}: the paper's values behind Fig. 3.

    Fig. 3 itself is an image without printed numbers, so only what the text states is used:
    - `test` (in distribution), every Table II row: SR as printed and CR = CR obs + CR npc +
      CR robot (any collision; the sum of three figures rounded to 2 digits, so within 0.015).
    - `unseen_layouts`: CoopUQ's SR 0.87.
    - `dense_crowd`: "the SR drops most by 24 % for the non-cooperative baseline" -- read as
      CMARL with uncertainty, no cooperation (the strongest no-cooperation row, the policy the
      pipeline trains for fusion=none): 0.75 × (1 − 0.24) = 0.57; CoopUQ "only a 7.7 %
      reduction": 0.91 × (1 − 0.077) = 0.84; CR 0.22 for "CMARL without uncertainty-aware
      fusion" -- read as CMARL with uncertainty, early (the row CoopUQ adds uncertainty fusion
      to) -- and 0.13 for CoopUQ.
    - `rushing`: CoopUQ's "smallest SR drop of only 3.3 %": 0.91 × (1 − 0.033) = 0.88.
    The drops are relative, as every percentage in the paper's text is (0.71 → 0.78 is its
    "+9.9 %").
    """
    out = {
        key: {"test": {"SR": row["SR"][0], "CR": sum(row[m][0] for m in COLLISION_KINDS)}}
        for key, row in TABLE2.items()
    }
    coopuq = ("coopuq", "early")
    out[coopuq]["unseen_layouts"] = {"SR": 0.87}
    out[coopuq]["dense_crowd"] = {"CR": 0.13}
    out[("cmarl_uncertainty", "early")]["dense_crowd"] = {"CR": 0.22}
    for key, drops in FIG3_SR_DROPS.items():
        for scenario, drop in drops.items():
            out[key].setdefault(scenario, {})["SR"] = _dropped(key, drop)
    return out


# The out-of-distribution SRs the paper states only as relative drops from Table II's SR:
# (method, fusion) -> scenario -> the drop (0.077: 7.7 %). Fig. 3 marks these apart.
FIG3_SR_DROPS = {
    ("coopuq", "early"): {"dense_crowd": 0.077, "rushing": 0.033},
    ("cmarl_uncertainty", "none"): {"dense_crowd": 0.24},
}
FIG3 = _fig3_paper()
