"""The paper's reported figures (shared/paper/reference_results.md), for side-by-side columns."""

from __future__ import annotations

# Table I, 3 robots: (cooperation, aggregate) -> horizon -> metric -> (mean, std).
# The table gives the 1-step figures; the text gives early fusion at 5 steps (SSIM 0.86,
# IoU 0.69).
TABLE1 = {
    ("none", "none"): {
        1: {"ssim": (0.73, 0.00), "wmse": (0.17, 0.00), "iou": (0.55, 0.01), "fps": (79.6, 0.2)},
    },
    ("late", "max"): {
        1: {
            "ssim": (0.86, 0.01),
            "ssim_delay": (0.85, 0.01),
            "wmse": (0.09, 0.00),
            "wmse_delay": (0.09, 0.01),
            "iou": (0.69, 0.01),
            "iou_delay": (0.67, 0.02),
            "bandwidth": (0.39, None),
            "fps": (70.7, 0.3),
        },
    },
    ("early", "none"): {
        1: {
            "ssim": (0.90, 0.00),
            "ssim_delay": (0.89, 0.01),
            "wmse": (0.06, 0.00),
            "wmse_delay": (0.06, 0.01),
            "iou": (0.75, 0.01),
            "iou_delay": (0.73, 0.01),
            "bandwidth": (0.02, None),
            "fps": (73.2, 0.3),
        },
        5: {"ssim": (0.86, None), "iou": (0.69, None)},
    },
}

METHOD_NAMES = {
    ("none", "none"): ("SOGMP++", "No cooperation"),
    ("late", "max"): ("Ours", "Late fusion (max)"),
    ("late", "uncertainty"): ("Ours", "Late fusion (uncertainty)"),
    ("early", "none"): ("Ours", "Early fusion"),
    ("early", "uncertainty"): ("CoopUQ", "Early + uncertainty fusion"),
    ("middle", "none"): ("Ours", "Middle fusion"),
}
ORDER = list(METHOD_NAMES)
