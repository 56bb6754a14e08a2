"""The occupancy-grid convention shared by every grid module: size and resolution.

Indexing and cell extents: docs/conventions.md, "The occupancy grid".
"""

from __future__ import annotations

import math

import numpy as np

GRID_SIZE = 64
GRID_RESOLUTION = 0.1


def _check_grid(size: int, resolution: float) -> tuple[int, float]:
    """Validated (size, resolution): size an even int >= 2, resolution finite and > 0."""
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 2 or size % 2:
        raise ValueError(f"size must be an even int >= 2, got {size!r}")
    res = float(resolution)
    if not (math.isfinite(res) and res > 0.0):
        raise ValueError(f"resolution must be finite and > 0, got {resolution!r}")
    return int(size), res
