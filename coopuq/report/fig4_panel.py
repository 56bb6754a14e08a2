"""Drawing Fig. 4's panel from grids (no models): the input at t, then columns of forecasts.

Every grid is drawn in the ego frame at t, in metres: forward (+x) to the right, left (+y)
up, as `imshow(grid, origin="lower")` shows `grid[row, col]` (docs/conventions.md); the ego
robot is a red triangle at the origin pointing forward. The occupancy columns share a colour
bar; each run of uncertainty columns that show the same quantity gets its own, labelled with
what that is (`uncertainty_meaning`: a robot's own entropy, eq. 9, or the fused uncertainty
of eq. 11); every panel has a 1 m scale bar.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

OCCUPANCY_CMAP = "gray_r"  # 0 free (white) .. 1 occupied (black)
UNCERTAINTY_CMAP = "magma"
SCALE_BAR_M = 1.0
OWN_UNCERTAINTY = "own uncertainty: entropy of the samples / ln 2 (eq. 9)"
FUSED_UNCERTAINTY = "fused uncertainty across robots (eq. 11)"
MAX_FUSED_UNCERTAINTY = "entropy of the max-fused map / ln 2"
OCCUPANCY_LABEL = "occupancy probability (0 free, 1 occupied)"


def uncertainty_meaning(fusion: str, aggregate: str) -> str:
    """What the `uncertainty` map of a CooperativePredictor(fusion, aggregate) is
    (coopuq.models.cooperative): eq. 11 where forecasts are fused by their uncertainty, the
    entropy of the fused map for max fusion, else the ego's own eq. 9."""
    if fusion in ("early", "late") and aggregate == "uncertainty":
        return FUSED_UNCERTAINTY
    if fusion in ("early", "late") and aggregate == "max":
        return MAX_FUSED_UNCERTAINTY
    return OWN_UNCERTAINTY


@dataclass(frozen=True)
class Fig4Column:
    """One column of the panel: a title and one (H, W) grid per shown horizon step."""

    title: str
    kind: str  # "occupancy" or "uncertainty": which colour scale
    grids: list[np.ndarray]
    scale_label: str = ""  # the colour bar's label (default: by kind)

    @property
    def bar_label(self) -> str:
        if self.scale_label:
            return self.scale_label
        return OCCUPANCY_LABEL if self.kind == "occupancy" else OWN_UNCERTAINTY


def _scale_bar(ax, font_size: float) -> None:
    """A 1 m bar in the lower left (the axes are in metres), on a light box to stay legible."""
    from matplotlib.font_manager import FontProperties
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    bar = AnchoredSizeBar(
        ax.transData,
        SCALE_BAR_M,
        f"{SCALE_BAR_M:g} m",
        "lower left",
        pad=0.3,
        borderpad=0.3,
        color="tab:blue",
        frameon=True,
        size_vertical=0.08,
        fontproperties=FontProperties(size=font_size),
    )
    bar.patch.set_alpha(0.75)
    ax.add_artist(bar)


def _grid_panel(ax, grid: np.ndarray, cmap: str, resolution: float, title: str):
    """Draw `grid` in ego metres (forward +x to the right, left +y up: docs/conventions.md)
    with the ego robot as a triangle pointing forward; returns the image for a colour bar."""
    h, w = grid.shape
    extent = (-w * resolution / 2, w * resolution / 2, -h * resolution / 2, h * resolution / 2)
    im = ax.imshow(np.asarray(grid), origin="lower", extent=extent, cmap=cmap, vmin=0, vmax=1)
    ax.plot([0.0], [0.0], marker=">", color="red", markeredgecolor="white", ms=8, ls="none")
    ax.set_title(title, fontsize=9)
    _scale_bar(ax, 8)
    return im


def fig4_figure(
    input_title: str,
    input_grid: np.ndarray,
    steps: list[int],
    columns: list[Fig4Column],
    resolution: float,
    title: str,
):
    """The Fig. 4 panel as a matplotlib Figure: the input at t (spanning the rows, with metre
    axes), then one column per entry of `columns` and one row per horizon step in `steps`
    (0-based), occupancy columns before uncertainty columns; consecutive columns of one kind
    and one colour bar label share that bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    occupancy = [c for c in columns if c.kind == "occupancy"]
    uncertainty = [c for c in columns if c.kind == "uncertainty"]
    if len(occupancy) + len(uncertainty) != len(columns):
        raise ValueError(f"column kinds must be occupancy or uncertainty: {columns!r}")
    n = len(steps)
    groups: list[list[Fig4Column]] = []
    for c in occupancy + uncertainty:
        if groups and (groups[-1][0].kind, groups[-1][0].bar_label) == (c.kind, c.bar_label):
            groups[-1].append(c)
        else:
            groups.append([c])
    ratios = [float(n)]
    for g in groups:
        ratios += [1.0] * len(g) + [0.06]
    fig = plt.figure(figsize=(2.3 * sum(ratios) + 0.6, 2.3 * n + 0.9), layout="constrained")
    gs = fig.add_gridspec(n, len(ratios), width_ratios=ratios)
    ax = fig.add_subplot(gs[:, 0])
    _grid_panel(ax, input_grid, OCCUPANCY_CMAP, resolution, input_title)
    ax.set_xlabel("x forward [m]")
    ax.set_ylabel("y left [m]")
    col = 1
    for group in groups:
        for c in group:
            cmap = OCCUPANCY_CMAP if c.kind == "occupancy" else UNCERTAINTY_CMAP
            for row, (s, grid) in enumerate(zip(steps, c.grids, strict=True)):
                ax = fig.add_subplot(gs[row, col])
                im = _grid_panel(ax, grid, cmap, resolution, f"{c.title}, t+{s + 1}")
                ax.set_xticks([])
                ax.set_yticks([])
            col += 1
        fig.colorbar(im, cax=fig.add_subplot(gs[:, col]), label=group[0].bar_label)
        col += 1
    fig.suptitle(title, fontsize=10)
    return fig
