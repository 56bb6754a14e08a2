"""Uncertainty of the reported rates: Wilson score intervals and spreads across robots.

Table II reports SR ± the std across the three robots (the paper) and across seeds (the
navigation job); a rate over n robot-episodes also gets its 95 % Wilson interval, which, unlike
the normal approximation, stays inside [0, 1] and is sensible at 0 and n successes.
"""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054  # the two-sided 95 % standard normal quantile


def wilson_interval(count: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a rate count / n:
    (p̂ + z²/2n ± z √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n), with p̂ = count / n.

    (nan, nan) when n is 0; a ValueError when count is not in [0, n].
    """
    if n == 0:
        return (math.nan, math.nan)
    if not 0 <= count <= n:
        raise ValueError(f"wilson_interval: count {count} is not in [0, n={n}]")
    p = count / n
    z2 = z * z
    centre = p + z2 / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    scale = 1 + z2 / n
    # the bounds are exactly 0 at count 0 and 1 at count n; rounding must not move them past p̂
    lo = 0.0 if count == 0 else min(p, (centre - half) / scale)
    hi = 1.0 if count == n else max(p, (centre + half) / scale)
    return (lo, hi)


def spread(values) -> dict:
    """mean, per-slot values and their population std (ddof 0) of one metric per robot slot
    (or per seed); NaN slots (a robot that never succeeded has no NT) are left out of the mean
    and std, and are None in `per_robot`."""
    v = np.asarray(values, dtype=float)
    ok = v[np.isfinite(v)]
    return {
        "mean": float(ok.mean()) if ok.size else None,
        "per_robot": [float(x) if np.isfinite(x) else None for x in v],
        "robot_std": float(ok.std()) if ok.size else None,
    }
