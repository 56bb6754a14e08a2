"""Table II from hand-made navigate metrics.json files: merging over seeds, the pooled Wilson
interval, row order, the `ours (paper)` cells, CSV and LaTeX, bad files, and the paper's
figures against reference_results.md."""

import csv
import io
import math
import re
import statistics

import pytest
from scipy.stats import binomtest

from coopuq.report.markdown import cells
from coopuq.report.paper import FIG3, TABLE2, TABLE2_COLUMNS, TABLE2_NAMES
from coopuq.report.table2 import collect, rows, write_table2
from tests.conftest import fixtures_dir
from tests.navigate_fixtures import EPISODES, job, scenario, sweep, write

PAPER = fixtures_dir().parent / "paper"


def md_lines(md: str) -> list[str]:
    return [x for x in md.splitlines() if x.startswith("|")]


def md_row(md: str, first: str) -> list[str]:
    (row,) = [cells(x) for x in md_lines(md) if cells(x)[0] == first]
    return row


@pytest.fixture
def written(tmp_path):
    lines = []
    paths = write_table2(sweep(tmp_path), skipped=lines.append)
    return tmp_path, paths, lines


def test_seeds_merge_to_their_mean_with_the_std_across_seeds(written):
    root, paths, lines = written
    assert [p.name for p in paths] == ["table2.md", "table2.csv", "table2.tex"] and not lines
    (r,) = [r for r in rows(collect(root)) if r["method"] == "coopuq"]
    test = r["scenarios"]["test"]
    assert test["seeds"] == [0, 1] and test["spread"] == "seeds"
    # seed 0 succeeds 6 + 7 + 8 of 30 robot-episodes, seed 1 5 + 5 + 8
    sr = test["metrics"]["SR"]
    assert sr["mean"] == pytest.approx((21 / 30 + 18 / 30) / 2)
    assert sr["std"] == pytest.approx(math.sqrt(((0.7 - 0.65) ** 2 + (0.6 - 0.65) ** 2) / 1))
    # NT: seed means 11 and 12 s (robots 10, 11, 12 s and 11, 12, 13 s)
    assert test["metrics"]["NT"]["mean"] == pytest.approx(11.5)
    assert test["metrics"]["NT"]["std"] == pytest.approx(statistics.stdev([11.0, 12.0]))
    # TR: the rest, 3 of 30 and 4 of 30
    assert test["metrics"]["TR"]["mean"] == pytest.approx((3 / 30 + 4 / 30) / 2)


def test_rates_pool_their_counts_over_seeds_into_a_wilson_interval(written):
    root, _, _ = written
    (r,) = [r for r in rows(collect(root)) if r["method"] == "coopuq"]
    sr = r["scenarios"]["test"]["metrics"]["SR"]
    assert (sr["count"], sr["n"]) == (39, 60)
    ci = binomtest(39, 60).proportion_ci(method="wilson")  # an independent implementation
    assert sr["ci95"] == pytest.approx((ci.low, ci.high), abs=1e-12)
    cr = r["scenarios"]["test"]["metrics"]["CR"]  # any collision: 6 of 30, then 8 of 30
    assert (cr["count"], cr["n"], cr["pooled"]) == (14, 60, pytest.approx(14 / 60))
    table = list(csv.DictReader(io.StringIO((root / "table2.csv").read_text())))
    row = next(x for x in table if x["method"] == "coopuq")
    assert float(row["SR_ci95_lo"]) == pytest.approx(ci.low, rel=1e-5)
    assert float(row["SR_ci95_hi"]) == pytest.approx(ci.high, rel=1e-5)
    assert (row["SR_count"], row["SR_n"], row["seed_list"], row["spread"]) == (
        "39",
        "60",
        "0;1",
        "seeds",
    )
    assert float(row["SR_paper"]) == 0.91 and float(row["SR_paper_std"]) == 0.03


def test_rows_follow_the_paper_with_ours_beside_the_paper(written):
    root, _, _ = written
    md = (root / "table2.md").read_text()
    body = [cells(x)[0] for x in md_lines(md)[2:]]
    assert body == [
        "NavMesh",
        "Prediction",
        "CMARL with uncertainty fusion (CoopUQ)",
        "ORCA (privileged)",
    ]
    coopuq = md_row(md, "CMARL with uncertainty fusion (CoopUQ)")
    assert coopuq[1:4] == ["Early", "2", "0.65 ± 0.07 (0.91 ± 0.03)"]
    assert coopuq[5] == "0.15 ± 0.07 (0.02 ± 0.01)"  # CR npc: 3 of 30, then 6 of 30
    assert coopuq[8] == "11.50 ± 0.71 (9.32 ± 0.15)"  # NT
    # one seed: ± is the std across the robots (0.4, 0.4, 0.3), as the paper's
    navmesh = md_row(md, "NavMesh")
    assert navmesh[1:4] == ["No", "1", "0.37 ± 0.05 (0.39 ± 0.05)"]
    assert navmesh[4] == "0.00 (0.00)"  # CR obs: 0 of 30, the paper's 0.00 ± 0.00
    # right after the paper's columns, the metrics the paper lacks, without a paper figure
    assert navmesh[11:] == ["0.06 ± 0.01", "0.35 ± 0.05", "1.60 ± 0.08"]
    assert md_row(md, "Method")[10:] == ["AA (m/s²) ↓", "ITR ↓", "SD (m) ↑", "AA authors (m/s) ↓"]
    orca = md_row(md, "ORCA (privileged)")
    assert orca[3] == "0.93 ± 0.05"  # no paper figure
    assert "the sample std across training seeds where Seeds ≥ 2" in md
    assert f"{EPISODES} episodes per training seed" in md and "evaluation seed 10000" in md
    assert "Privileged: reads the pedestrians' true positions" in md
    tex = (root / "table2.tex").read_text()
    assert r"\multicolumn{3}{c}{CR $\downarrow$}" in tex and r"\cmidrule(lr){5-7}" in tex
    assert r"0.65 $\pm$ 0.07 (0.91 $\pm$ 0.03)" in tex
    body = tex.split(r"\midrule")
    assert len(body) == 3 and "ORCA" in body[2] and "ORCA" not in body[1]


def test_two_jobs_of_one_seed_are_an_error_naming_both(tmp_path):
    sweep(tmp_path)
    again = write(tmp_path, "again", job("coopuq", "early", 1, {"test": scenario({})}))
    expected = "two navigate jobs of method=coopuq fusion=early seed=1"
    with pytest.raises(ValueError, match=expected) as err:
        write_table2(tmp_path)
    assert str(again) in str(err.value) and "1-coopuq-early-seed1" in str(err.value)


def test_bad_files_are_skipped_with_one_line_each(tmp_path):
    sweep(tmp_path)
    bad_seed = write(tmp_path, "bad-seed", job("prediction", "early", "x", {"test": scenario({})}))
    broken = scenario({})
    broken["metrics"]["SR"]["count"] = 31  # more successes than robot-episodes
    too_many = write(tmp_path, "too-many", job("perception", "early", 0, {"test": broken}))
    write(tmp_path, "not-json", "{not json")  # jobs_in's to report, not this table's
    write(tmp_path, "another-job", {"job": "predict"})
    lines = []
    write_table2(tmp_path, skipped=lines.append)
    assert len(lines) == 2
    assert lines[0].startswith(f"report   skipped {bad_seed}:")
    assert "seed must be an integer" in lines[0]
    assert str(too_many) in lines[1] and "scenarios.test.metrics.SR.count (31) exceeds" in lines[1]
    md = (tmp_path / "table2.md").read_text()
    assert "Perception only" not in md and md_row(md, "Prediction")[1] == "Late"


def test_the_sweep_callback_prints_table2_and_the_figure(tmp_path, monkeypatch, capsys):
    from coopuq.report import callback, fig3

    drawn = []
    monkeypatch.setattr(fig3, "write_fig3", lambda d, skipped: drawn.append(d) or d / "fig3.png")
    sweep(tmp_path)
    assert callback.report_sweep(tmp_path) == ["navigate"]
    out = capsys.readouterr().out
    assert (
        f"table    {tmp_path / 'table2.md'}" in out and f"figure   {tmp_path / 'fig3.png'}" in out
    )
    assert (tmp_path / "table2.md").read_text() in out and drawn == [tmp_path]


def test_no_test_scenario_no_table(tmp_path):
    write(tmp_path, "ood", job("navmesh", "none", 0, {"rushing": scenario({})}))
    assert write_table2(tmp_path) == [] and not (tmp_path / "table2.md").exists()


# -- the paper's figures ---------------------------------------------------------------


def _reference() -> str:
    path = PAPER / "reference_results.md"
    if not path.is_file():
        pytest.skip(f"{path} is absent (set COOPUQ_FIXTURES to shared/fixtures)")
    return path.read_text(encoding="utf-8")


def test_table2_matches_reference_results():
    text = _reference().split("## Table II", 1)[1].split("##", 1)[0]
    by_name = {(name, coop.lower()): key for key, (name, coop) in TABLE2_NAMES.items()}
    seen = set()
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 2 + len(TABLE2_COLUMNS) or cells[0] == "method" or "---" in line:
            continue
        key = by_name[(cells[0], cells[1])]
        seen.add(key)
        for metric, printed in zip(TABLE2_COLUMNS, cells[2:], strict=True):
            mean, _, std = printed.partition(" ± ")
            assert TABLE2[key][metric][0] == float(mean), (key, metric)
            if std:
                assert TABLE2[key][metric][1] == float(std), (key, metric)
    assert seen == set(TABLE2) and len(seen) == 12


def test_table2_stds_match_the_papers_table():
    path = PAPER / "coopuq_paper.txt"
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    text = path.read_text(encoding="utf-8").split("TABLE II:", 1)[1]
    printed = [
        re.findall(r"(\d+\.\d+) ± (\d+\.\d+)", line)
        for line in text.splitlines()
        if len(re.findall("±", line)) == len(TABLE2_COLUMNS)
    ][:12]
    ours = [[(f"{m:.2f}", f"{s:.2f}") for m, s in TABLE2[key].values()] for key in TABLE2]
    assert [[(a, b) for a, b in row] for row in printed] == ours


def test_fig3_values_come_from_the_text():
    text = _reference().split("## Fig. 3", 1)[1].split("##", 1)[0]
    for figure in ("SR 0.87", "drops 24 %", "CoopUQ 7.7 %", "CR 0.22", "0.13 for CoopUQ", "3.3 %"):
        assert figure in " ".join(text.split()), figure
    coopuq = FIG3[("coopuq", "early")]
    assert coopuq["unseen_layouts"]["SR"] == 0.87
    assert coopuq["dense_crowd"] == {"SR": pytest.approx(0.91 * 0.923), "CR": 0.13}
    assert coopuq["rushing"]["SR"] == pytest.approx(0.91 * 0.967)
    assert FIG3[("cmarl_uncertainty", "none")]["dense_crowd"]["SR"] == pytest.approx(0.57)
    assert FIG3[("navmesh", "none")]["test"]["CR"] == pytest.approx(0.00 + 0.41 + 0.19)


def test_markdown_states_scale_and_budget_first_and_lines_up_in_a_terminal(tmp_path):
    root = sweep(tmp_path)
    write(root, "learned", job("coopuq", "early", 2, {"test": scenario({})}, max_steps=200,
                               policy_env_steps=2400))  # fmt: skip
    write_table2(root, skipped=lambda line: None)
    md = (root / "table2.md").read_text()
    top = md.split("\n|")[0]
    assert top.startswith("**Table II** (the test scenario, in distribution) at scale `smoke`")
    assert "they are not results" in top  # smoke: a pipeline check
    assert "learned policies trained for 2,400 environment steps" in top
    assert "(the authors' code: 1.5 M)" in top
    assert "episodes of 200 steps (20 s) per training seed" in top
    table = md_lines(md)
    assert len({len(x) for x in table}) == 1  # every line as long: the columns line up
    bars = {tuple(i for i, ch in enumerate(x) if ch == "|") for x in table}
    assert len(bars) == 1 and "|  |" not in md and "| |" not in md  # no blank column


def test_learning_curves_of_learned_policies_are_copied_beside_table2(tmp_path):
    root = sweep(tmp_path)
    png = b"\x89PNG\r\n\x1a\n fake curves"
    (root / "multirun" / "0-coopuq-early-seed0" / "learning_curves.png").write_bytes(png)
    outside = tmp_path.parent / f"{tmp_path.name}-outside.png"
    outside.write_bytes(b"not ours")
    (root / "multirun" / "1-coopuq-early-seed1" / "learning_curves.png").symlink_to(outside)
    paths = write_table2(root, skipped=lambda line: None)
    assert [p.name for p in paths[3:]] == ["learning_curves_coopuq_early_seed0.png"]
    assert (root / "learning_curves_coopuq_early_seed0.png").read_bytes() == png


def _learned_tops(tmp_path, *extras: dict) -> str:
    root = tmp_path / "sweep"
    for k, extra in enumerate(extras):
        write(root, f"{k}", job(*extra.pop("row"), 0, {"test": scenario({})}, **extra))
    write(root, "nav", job("navmesh", "none", 0, {"test": scenario({})}))
    write_table2(root, skipped=lambda line: None)
    return (root / "table2.md").read_text().split("\n|")[0]


def test_the_header_says_which_learned_rows_started_from_a_teacher_and_were_shipped(tmp_path):
    top = _learned_tops(
        tmp_path / "a",
        {"row": ("coopuq", "early"), "warm_start": "orca", "shipped": "demo-coopuq-early-seed0"},
        {"row": ("perception", "none"), "warm_start": "orca"},
    )
    assert "- Warm start: every learned row imitated the privileged ORCA robot (DAgger" in top
    assert "coopuq/shipped/" in top and "demo-coopuq-early-seed0" in top
    mixed = _learned_tops(
        tmp_path / "b",
        {"row": ("coopuq", "early"), "warm_start": "orca"},
        {"row": ("perception", "none"), "warm_start": "none"},
    )
    assert "- Warm start (rl.teacher.name) per row: " in mixed
    assert "orca" in mixed and "none" in mixed and "Shipped" not in mixed
    scratch = _learned_tops(tmp_path / "c", {"row": ("coopuq", "early"), "warm_start": "none"})
    assert "- Warm start: none (every learned row learned by RL from scratch" in scratch
    older = _learned_tops(tmp_path / "d", {"row": ("coopuq", "early")})  # files before the field
    assert "Warm start" not in older
