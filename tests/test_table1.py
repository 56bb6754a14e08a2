"""Table I from hand-made metrics.json files: rows, the `ours (paper)` cells, CSV, LaTeX."""

import csv
import io
import json
from pathlib import Path

import pytest

from coopuq.report.markdown import cells
from coopuq.report.table1 import rows, write_table1
from coopuq.report.table1_formats import csv_text, latex, markdown

H = 5
# Distinct values per metric key, so a cell shows which key it was read from.
BASE = {
    "ssim": 0.61,
    "wmse": 0.21,
    "iou": 0.41,
    "ssim_global": 0.71,
    "ssim_authors": 0.81,
    "wmse_authors": 0.11,
    "iou_authors": 0.51,
}


def block(shift: float = 0.0, metrics=BASE, std: float = 0.0) -> dict:
    """{metric: {"mean": [h], "std": [h]}}: step 1 at BASE + shift, step h 0.05 lower."""
    return {
        m: {"mean": [v + shift] + [v + shift - 0.05] * (H - 1), "std": [std] * H}
        for m, v in metrics.items()
    }


def row(coop, agg, decoder, cooperative=True, **extra) -> dict:
    conds = {"no_delay": block()}
    if cooperative:
        conds |= {"delay": block(-0.01), "noise": block(-0.04)}
    return {
        "cooperation": coop,
        "aggregate": agg,
        "decoder": decoder,
        "conditions": conds,
        "fps": 72.0,
        "fps_spread": [65.0, 75.0],
        "bandwidth_MBps": 0.0123 if cooperative else None,
        **extra,
    }


def job(fusion, *variants, labels="fused_scans", **extra) -> dict:
    return {"job": "predict", "fusion": fusion, "labels": labels, "rows": list(variants), **extra}


def sweep(tmp_path: Path, *jobs) -> Path:
    for k, j in enumerate(jobs):
        (tmp_path / f"{k}").mkdir()
        (tmp_path / f"{k}" / "metrics.json").write_text(json.dumps(j))
    return tmp_path


def md_row(md: str, *first: str) -> list[str]:
    """The cells of the one table row whose first cells are `first`."""
    table = [cells(x) for x in md.splitlines() if x.startswith("|")]
    (row_,) = [c for c in table if tuple(c[: len(first)]) == first]
    return row_


@pytest.fixture
def new_schema(tmp_path):
    """A sweep in the new layout, its table written."""
    sweep(
        tmp_path,
        job("early", row("early", "none", "direct", oracle=block(-0.1))),
        job(
            "none",
            row("none", "none", "autoregressive", cooperative=False),
            row("none", "none", "direct", cooperative=False),
        ),
        job("persistence", row("persistence", "none", None, cooperative=False)),
        job("late", row("late", "max", "direct")),
        job("result of another job", job="episodes"),  # not a prediction job: ignored
    )
    names = [p.name for p in write_table1(tmp_path)]
    assert names == ["table1.md", "table1.csv", "table1.tex", "table1_oracle.tex"]
    return tmp_path


def main_table(sweep_dir: Path) -> str:
    return (sweep_dir / "table1.md").read_text().split("Scored on true occupancy")[0]


def test_cells_put_ours_beside_the_paper_with_the_paper_metric_definitions(new_schema):
    md = main_table(new_schema)
    head = md_row(md, "Method")
    assert head[:6] == ["Method", "Cooperation", "h", "SSIM ↑", "SSIM 200 ms ↑", "SSIM noise ↑"]
    early = dict(zip(head, md_row(md, "Ours", "Early fusion (direct)", "1"), strict=True))
    # paper definitions: ssim_authors, wmse_authors, iou_authors, with the paper's figures
    assert early["SSIM ↑"] == "0.81 (0.90)"
    assert early["SSIM 200 ms ↑"] == "0.80 (0.89)"
    assert early["SSIM noise ↑"] == "0.77"  # the paper has no noise condition
    assert early["WMSE ↓"] == "0.11 (0.06)" and early["IoU 200 ms ↑"] == "0.50 (0.73)"
    assert early["MB/s ↓"] == "0.012 (0.02)"
    assert early["FPS ↑"] == "72.0 [65.0–75.0] (73.2)"
    # our definitions in their own columns, without paper figures
    assert (early["SSIM local ↑"], early["WMSE bal. ↓"], early["IoU ours ↑"]) == (
        "0.61",
        "0.21",
        "0.41",
    )
    early5 = dict(zip(head, md_row(md, "Ours", "Early fusion (direct)", "5"), strict=True))
    assert early5["SSIM ↑"] == "0.76 (0.86)" and early5["WMSE ↓"] == "0.06"  # text: no WMSE
    none1 = dict(zip(head, md_row(md, "SOGMP++", "No cooperation (direct)", "1"), strict=True))
    assert none1["SSIM ↑"] == "0.81 (0.73)" and none1["SSIM 200 ms ↑"] == "–"
    assert none1["MB/s ↓"] == "–"
    persistence = md_row(md, "Persistence", "Last own grid held", "1")
    assert persistence[3] == "0.81"  # no paper figure for the baseline


def test_rows_are_ordered_baseline_first_and_split_by_decoder(new_schema):
    md = main_table(new_schema)
    names = [
        line.split("|")[2].strip() + " h" + line.split("|")[3].strip()
        for line in md.splitlines()
        if line.startswith("| ") and not line.startswith("| Method")
    ]
    assert names == [
        "Last own grid held h1",
        "Last own grid held h5",
        "No cooperation (autoregressive) h1",
        "No cooperation (autoregressive) h5",
        "No cooperation (direct) h1",
        "No cooperation (direct) h5",
        "Late fusion (max) (direct) h1",
        "Late fusion (max) (direct) h5",
        "Early fusion (direct) h1",
        "Early fusion (direct) h5",
    ]


def test_legend_and_oracle_table(new_schema):
    md = (new_schema / "table1.md").read_text()
    (legend,) = [b for b in md.split("\n\n") if b.startswith("- Cells")]
    assert "**ours (paper)**" in legend
    assert "Labels: `fused_scans`, fused future scans" in legend
    assert "`ssim_authors`" in legend and "`iou`" in legend and "[their min–max]" in legend
    assert "Decoder: named in each row" in legend
    assert "Scored on true occupancy (oracle labels), no delay:" in md
    oracle = md.split("Scored on true occupancy")[1]
    head = md_row(oracle, "Method")
    early = dict(zip(head, md_row(oracle, "Ours", "Early fusion (direct)", "1"), strict=True))
    assert early["SSIM ↑"] == "0.71" and early["SSIM local ↑"] == "0.51"
    assert "SOGMP++" not in oracle  # only rows with oracle scores
    tex = (new_schema / "table1_oracle.tex").read_text()
    assert r"Early fusion (direct) & 1 & 0.71 & 0.01 & 0.41 & 0.51 & 0.11 & 0.31 \\" in tex


def test_csv_is_machine_readable_with_ours_std_and_paper_apart(new_schema):
    parsed = list(csv.DictReader(io.StringIO((new_schema / "table1.csv").read_text())))
    early = next(r for r in parsed if r["fusion"] == "early" and r["horizon"] == "1")
    assert early["decoder"] == "direct" and early["labels"] == "fused_scans"
    assert float(early["ssim_authors_no_delay"]) == pytest.approx(0.81)
    assert float(early["ssim_authors_no_delay_paper"]) == pytest.approx(0.90)
    assert float(early["ssim_noise"]) == pytest.approx(0.57)  # our SSIM under noise too
    assert early["ssim_authors_noise_paper"] == ""
    assert float(early["oracle_ssim_authors"]) == pytest.approx(0.71)
    assert (early["fps"], early["fps_min"], early["fps_max"], early["fps_paper"]) == (
        "72",
        "65",
        "75",
        "73.2",
    )
    none = next(r for r in parsed if r["cooperation"] == "No cooperation (direct)")
    assert none["ssim_delay"] == "" and none["bandwidth_MBps"] == "" and none["oracle_ssim"] == ""


def test_latex_groups_the_conditions_under_each_metric(new_schema):
    tex, _, notes = (new_schema / "table1.tex").read_text().partition(r"\end{tabular}")
    assert notes.startswith("\n% Cells: **ours (paper)**")
    assert r"\multicolumn{3}{c}{SSIM $\uparrow$}" in tex and r"\cmidrule(lr){4-6}" in tex
    assert " & no delay & 200 ms & noise & " in tex
    assert r"Ours & Early fusion (direct) & 1 & 0.81 (0.90) & 0.80 (0.89) & 0.77 &" in tex
    assert "72.0 [65.0--75.0] (73.2)" in tex and "–" not in tex


def test_seeds_merge_into_mean_and_std_and_today_s_files_still_load():
    """Two jobs (training seeds) of one row; files without decoder, labels, oracle,
    fps_spread or the authors' metrics (written before them) show those as not measured."""
    ours_only = {k: BASE[k] for k in ("ssim", "wmse", "iou")}
    old = []
    for ssim in (0.6, 0.7):
        variant = row("none", "none", None, cooperative=False, fps_std=1.0)
        del variant["decoder"], variant["fps_spread"]
        variant["conditions"]["no_delay"] = block(ssim - BASE["ssim"], ours_only, std=0.5)
        job_ = job("none", variant)
        del job_["labels"]
        old.append(job_)
    table = rows(old)
    assert [(r["horizon"], r["seeds"]) for r in table] == [(1, 2), (5, 2)]
    assert table[0]["ours"]["no_delay"]["ssim"][0] == pytest.approx(0.65)
    assert table[0]["ours"]["no_delay"]["ssim"][1] == pytest.approx(0.0707107, rel=1e-5)
    md = markdown(table)
    none1 = md_row(md, "SOGMP++", "No cooperation", "1")
    assert none1[3:7] == ["– (0.73)", "–", "–", "– (0.17)"]
    assert none1[-4:] == ["72.0 (79.6)", "0.65 ± 0.07", "0.25 ± 0.07", "0.45 ± 0.07"]
    assert "Labels: `None`" not in md and "not recorded in metrics.json" in md
    assert "Decoder" not in md and "oracle" not in md
    assert "ssim_no_delay_std" in csv_text(table) and r"\toprule" in latex(table)


def test_one_seed_keeps_its_evaluation_std():
    variant = row("late", "max", None)
    variant["conditions"]["no_delay"] = block(std=0.02)
    (h1, _) = rows([job("late", variant)])
    assert md_row(markdown([h1]), "Ours", "Late fusion (max)", "1")[3] == "0.81 ± 0.02 (0.86)"


def test_mixed_labels_are_named_in_each_row():
    table = rows(
        [
            job("none", row("none", "none", None, False), labels="scans"),
            job("early", row("early", "none", None), labels="fused_scans"),
        ]
    )
    names = [r["cooperation"] for r in table]
    assert names == ["No cooperation [scans]"] * 2 + ["Early fusion [fused_scans]"] * 2
    assert "Labels: they differ between jobs" in markdown(table)


def test_a_metrics_json_of_the_wrong_layout_is_one_line(tmp_path):
    broken = row("early", "none", None)
    del broken["conditions"]
    sweep(tmp_path, job("early", broken))
    with pytest.raises(ValueError, match=r"unexpected layout \(KeyError: 'conditions'\)"):
        write_table1(tmp_path)
    assert not (tmp_path / "table1.md").exists()


def test_a_stale_oracle_table_goes_when_the_jobs_have_none(tmp_path):
    (tmp_path / "table1_oracle.tex").write_text("old")
    sweep(tmp_path, job("none", row("none", "none", None, False)))
    assert [p.name for p in write_table1(tmp_path)] == ["table1.md", "table1.csv", "table1.tex"]
    assert not (tmp_path / "table1_oracle.tex").exists()


MACHINE = {"cpu": "AMD EPYC 7B13", "cores": 2, "threads": 2, "device": "cpu"}


def test_the_markdown_names_scale_budget_and_fps_hardware_first_and_lines_up(tmp_path):
    train = {"steps": 500, "max_steps": 500}
    extra = {"scale": "smoke", "train": train, "train_batch_size": 16, "eval_windows": 2000}
    sweep(
        tmp_path,
        job("early", row("early", "none", None), machine=MACHINE, **extra),
        job("none", row("none", "none", None, cooperative=False), machine=MACHINE, **extra),
    )
    write_table1(tmp_path)
    md = (tmp_path / "table1.md").read_text()
    top = md.split("\n|")[0]
    assert top.startswith("**Table I** at scale `smoke` (sized for tests:")
    assert "they are not results" in top  # so SSIM 0.01 (0.73) at smoke reads as what it is
    assert "each predictor trained for 500 steps of 16 windows" in top
    assert "up to 2,000 test windows per condition" in top
    assert "FPS measured on: AMD EPYC 7B13, 2 cores, 2 torch threads, CPU." in top
    main = [x for x in md.splitlines() if x.startswith("|")]  # no oracle table here
    assert len({len(x) for x in main}) == 1  # padded: every line of the table as long
    assert len({tuple(k for k, ch in enumerate(x) if ch == "|") for x in main}) == 1


def test_files_without_the_header_fields_say_so():
    from coopuq.report.table1 import setup
    from coopuq.report.table1_formats import header

    text = "\n".join(header(setup([job("none", row("none", "none", None, False))])))
    assert "at scale not recorded." in text and "trained for not recorded steps" in text
    assert "FPS measured on: hardware not recorded." in text


def test_the_machine_is_read_from_cpuinfo(tmp_path):
    from coopuq.machine import cpu_model, describe_machine

    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD  EPYC 7B13\n")
    assert cpu_model(info) == "AMD EPYC 7B13"
    machine = describe_machine(3)
    assert machine["threads"] == 3 and machine["cores"] >= 1 and machine["device"] == "cpu"
