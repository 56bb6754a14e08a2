"""Fig. 3 from hand-made navigate metrics.json files: its bars, intervals and paper markers,
the same bytes twice, and `python -m coopuq.report` on a sweep of navigate jobs only."""

import subprocess
import sys

import matplotlib
import pytest
from scipy.stats import binomtest

from coopuq.report.__main__ import main as report_main
from coopuq.report.fig3 import SCENARIO_NAMES, fig3_figure, write_fig3
from coopuq.report.table2 import collect, rows
from tests.navigate_fixtures import job, scenario, sweep, write

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    """A navigate-only sweep (with one unreadable file) reported by `python -m coopuq.report`."""
    root = sweep(tmp_path_factory.mktemp("sweep"))
    write(root, "broken", "{not json")
    write(root, "bad-seed", job("prediction", "early", "x", {"test": scenario({})}))
    return root


def test_the_report_command_builds_table2_and_fig3_from_navigate_jobs(reported, capsys):
    assert report_main([str(reported)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert f"wrote {reported / 'table2.md'}" in out and f"wrote {reported / 'fig3.png'}" in out
    assert [x for x in out.splitlines() if "skipped" in x] == [  # one line for each
        f"report   skipped {reported / 'broken' / 'metrics.json'}: not valid JSON "
        "(JSONDecodeError)",
        f"report   skipped {reported / 'bad-seed' / 'metrics.json'}: a navigate job's "
        "metrics.json: seed must be an integer, got 'x'",
    ]
    assert (reported / "table2.csv").is_file() and (reported / "table2.tex").is_file()
    assert (reported / "fig3.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (reported / "table1.md").exists()


def test_fig3_is_the_same_bytes_for_the_same_metrics(reported):
    path = reported / "fig3.png"  # drawn by the report command, unless that test did not run
    first = path.read_bytes() if path.exists() else write_fig3(reported).read_bytes()
    again = write_fig3(reported, skipped=lambda line: None)
    assert again == path and again.read_bytes() == first
    assert b"matplotlib" not in first  # no version (nor date) in the metadata


@pytest.fixture(scope="module")
def figure(reported):
    import matplotlib.pyplot as plt

    fig = fig3_figure(rows(collect(reported, skipped=lambda line: None)))
    yield fig
    plt.close(fig)


def test_bars_are_pooled_rates_with_wilson_intervals_and_paper_markers(figure):
    fig = figure
    sr, cr = fig.axes
    # NavMesh x 4 scenarios, Prediction and ORCA (test only), CoopUQ x 4, in Table II's order
    heights = [round(p.get_height(), 9) for p in sr.patches]
    navmesh, prediction, coopuq, orca = 11 / 30, 21 / 30, 39 / 60, 28 / 30
    coopuq_ood = (15 + 15) / 60  # 4 + 5 + 6 successes of 30 in each seed
    expected = [navmesh] * 4 + [prediction] + [coopuq] + [coopuq_ood] * 3 + [orca]
    assert heights == [round(v, 9) for v in expected]
    # the error bar of CoopUQ's in-distribution SR: the Wilson interval of 39 of 60
    ci = binomtest(39, 60).proportion_ci(method="wilson")
    (segment,) = sr.collections[5].get_segments()
    assert segment[:, 1] == pytest.approx([ci.low, ci.high])

    # the paper's markers: NavMesh and Prediction in test, CoopUQ in all four scenarios
    def markers(ax, marker: str = "D", face: str = "black") -> list[float]:
        return sorted(
            round(float(x.get_ydata()[0]), 4)
            for x in ax.lines
            if x.get_marker() == marker and x.get_markerfacecolor() == face
        )

    dense, rushing = round(0.91 * 0.923, 4), round(0.91 * 0.967, 4)  # relative drops
    assert markers(sr) == [0.39, 0.78, 0.91]  # Table II, in distribution
    assert markers(sr, "D", "white") == [0.87]  # stated in the text: unseen layouts
    assert markers(sr, "v") == sorted([dense, rushing])  # derived from the stated drops
    drops = sorted(t.get_text() for t in sr.texts if "%" in t.get_text())
    assert drops == ["−3.3 %", "−7.7 %"]
    assert markers(cr) == [0.06, 0.19, 0.6]  # Table II's obs + npc + robot
    assert markers(cr, "D", "white") == [0.13]  # the text's dense-crowd CR
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[:4] == [
        SCENARIO_NAMES[s] for s in ("test", "unseen_layouts", "dense_crowd", "rushing")
    ]
    assert "Success rate" in sr.get_title() and "Collision rate" in cr.get_title()


def test_no_figure_without_navigate_jobs(tmp_path):
    write(tmp_path, "predict", {"job": "predict", "fusion": "none", "rows": []})
    assert write_fig3(tmp_path) is None and not (tmp_path / "fig3.png").exists()
    write(tmp_path, "other", job("navmesh", "none", 0, {"train": scenario({})}))
    assert write_fig3(tmp_path) is None


def test_the_report_command_needs_predict_or_navigate_jobs(tmp_path, capsys):
    write(tmp_path, "episodes", {"job": "episodes"})
    assert report_main([str(tmp_path)]) == 2
    assert "no prediction or navigation metrics.json found" in capsys.readouterr().err


def test_python_m_coopuq_report_names_both_tables_in_its_help():
    command = [sys.executable, "-m", "coopuq.report", "--help"]
    r = subprocess.run(command, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.startswith("usage: python -m coopuq.report")
    assert "Table II and Fig. 3" in r.stdout and "job=navigate" in r.stdout


def test_zero_bars_differ_from_missing_ones_and_no_band_is_left_under_the_legend(figure):
    fig = figure
    sr, cr = fig.axes
    # Prediction and ORCA ran only `test`: three "not run" slots each, in both panels
    assert [t.get_text() for t in sr.texts].count("not run") == 6
    assert [t.get_text() for t in cr.texts].count("not run") == 6
    # their CRs are 0 (no collision in the fixtures): a visible base and a "0" each
    zero_bars = [p for p in cr.patches if p.get_height() == 0]
    assert len(zero_bars) == 2
    assert [t.get_text() for t in cr.texts].count("0") == 2
    bases = [ln for ln in cr.lines if ln.get_linewidth() == 4]
    assert len(bases) == 2 and all(list(ln.get_ydata()) == [0.0, 0.0] for ln in bases)
    fig.canvas.draw()
    to_figure = fig.transFigure.inverted()
    legend = fig.legends[0].get_window_extent().transformed(to_figure)
    top = sr.get_tightbbox(fig.canvas.get_renderer()).transformed(to_figure)
    assert 0 <= legend.y0 - top.y1 < 0.02  # the SR panel's title sits right under the legend
