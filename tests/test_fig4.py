"""Fig. 4's panel from synthetic grids: colour bars, metre axes and scale bar, the ego marker
pointing forward (+x, to the right), no empty panel."""

import numpy as np
import pytest
from matplotlib.image import AxesImage
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from coopuq.report.fig4_panel import (
    FUSED_UNCERTAINTY,
    OWN_UNCERTAINTY,
    Fig4Column,
    fig4_figure,
    uncertainty_meaning,
)

SIZE, RES = 64, 0.1


def grids(value: float) -> list[np.ndarray]:
    return [np.full((SIZE, SIZE), value, dtype=np.float32) for _ in range(2)]


@pytest.fixture(scope="module")
def figure():
    import matplotlib.pyplot as plt

    ahead = np.zeros((SIZE, SIZE), dtype=np.float32)
    ahead[32, 60:] = 1.0  # cells just ahead of the robot (docs/conventions.md: grid[32, 63])
    columns = [
        Fig4Column("ground truth", "occupancy", [ahead, ahead]),
        Fig4Column("no cooperation", "occupancy", grids(0.3)),
        Fig4Column("early + uncertainty", "occupancy", grids(0.6)),
        Fig4Column("uncertainty, none", "uncertainty", grids(0.2), OWN_UNCERTAINTY),
        Fig4Column("uncertainty, early", "uncertainty", grids(0.1), FUSED_UNCERTAINTY),
    ]
    fig = fig4_figure("past input at t", ahead, [0, 4], columns, RES, "test window 0")
    yield fig
    plt.close(fig)


def _images(fig):
    return [ax for ax in fig.axes if ax.images]


def test_every_panel_holds_a_grid_and_each_uncertainty_bar_names_its_quantity(figure):
    images = _images(figure)
    assert len(images) == 1 + 5 * 2  # the input, then 5 columns x 2 horizon steps
    bars = [ax for ax in figure.axes if ax not in images]
    assert [ax.get_ylabel() for ax in bars] == [
        "occupancy probability (0 free, 1 occupied)",
        "own uncertainty: entropy of the samples / ln 2 (eq. 9)",
        "fused uncertainty across robots (eq. 11)",
    ]
    for ax in bars:
        assert ax.get_ylim() == (0.0, 1.0)
    assert all(ax.get_visible() and ax.axison for ax in images)
    titles = [ax.get_title() for ax in images]
    assert titles[:3] == ["past input at t", "ground truth, t+1", "ground truth, t+5"]


def test_grids_are_in_ego_metres_with_a_scale_bar_and_the_ego_facing_right(figure):
    for ax in _images(figure):
        (im,) = [a for a in ax.get_children() if isinstance(a, AxesImage)]
        assert im.get_extent() == pytest.approx((-3.2, 3.2, -3.2, 3.2))
        assert im.origin == "lower"  # row 0 at the bottom: +y (left) up, +x (forward) right
        (ego,) = ax.lines
        assert ego.get_marker() == ">" and list(ego.get_xydata()[0]) == [0.0, 0.0]
        (bar,) = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
        assert bar.txt_label.get_text() == "1 m"
    inputs = _images(figure)[0]
    assert inputs.get_xlabel() == "x forward [m]" and inputs.get_ylabel() == "y left [m]"


def test_cells_ahead_of_the_robot_are_drawn_right_of_it(figure):
    figure.canvas.draw()
    ax = _images(figure)[1]  # ground truth, t+1: occupied cells at x in [2.8, 3.2), y ~ 0
    pixels = np.asarray(figure.canvas.buffer_rgba())[..., :3].astype(int)
    height = pixels.shape[0]
    to_px = ax.transData.transform
    (ahead_x, ahead_y), (behind_x, behind_y) = to_px([(3.0, 0.05), (-3.0, 0.05)])
    assert pixels[round(height - ahead_y), round(ahead_x)].max() < 60  # dark: occupied
    assert pixels[round(height - behind_y), round(behind_x)].min() > 200  # white: free


def test_a_column_of_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="occupancy or uncertainty"):
        fig4_figure("in", grids(0)[0], [0], [Fig4Column("x", "other", grids(0)[:1])], RES, "t")


def test_columns_showing_the_same_quantity_share_one_colour_bar():
    import matplotlib.pyplot as plt

    columns = [
        Fig4Column("forecast", "occupancy", grids(0.5)),
        Fig4Column("uncertainty, none", "uncertainty", grids(0.2)),
        Fig4Column("uncertainty, middle", "uncertainty", grids(0.3), OWN_UNCERTAINTY),
    ]
    fig = fig4_figure("input", grids(0.0)[0], [0, 4], columns, RES, "t")
    bars = [ax for ax in fig.axes if not ax.images]
    assert [ax.get_ylabel() for ax in bars] == [
        "occupancy probability (0 free, 1 occupied)",
        OWN_UNCERTAINTY,
    ]
    plt.close(fig)


@pytest.mark.parametrize(
    "fusion, aggregate, meaning",
    [
        ("none", "none", OWN_UNCERTAINTY),  # eq. 9 of the ego's own samples
        ("middle", "none", OWN_UNCERTAINTY),
        ("early", "none", OWN_UNCERTAINTY),  # one early-fused forecast, its own samples
        ("early", "uncertainty", FUSED_UNCERTAINTY),  # eq. 10-11 across robots
        ("late", "uncertainty", FUSED_UNCERTAINTY),
        ("late", "max", "entropy of the max-fused map / ln 2"),
    ],
)
def test_the_uncertainty_label_follows_the_cooperative_predictor(fusion, aggregate, meaning):
    """coopuq.models.cooperative: eq. 11 with aggregate=uncertainty; for max fusion the entropy
    of the fused map; eq. 9 of the ego's samples in the single-forecast modes."""
    assert uncertainty_meaning(fusion, aggregate) == meaning
