"""The paper's reported figures (shared/paper/reference_results.md) and the names of Table I's rows.

`TABLE1`: (cooperation, aggregate) -> horizon -> {condition: {metric: (mean, std)},
"bandwidth": (mean, None), "fps": (mean, std)}, with condition `no_delay` or `delay` (200 ms)
and metric `ssim`, `wmse` or `iou` as the paper reports them (its authors' definitions; the
table picks which of our keys matches each). The table gives the 1-step figures; the text
gives early fusion at 5 steps (SSIM 0.86, IoU 0.69). The paper has no noise condition, no
persistence baseline and no middle fusion.
"""

from __future__ import annotations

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
