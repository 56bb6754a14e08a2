"""Fig. 4-style panel from a sweep: one test window's ground truth, forecasts without and with
cooperation, and their uncertainty (drawn by `coopuq.report.fig4_panel`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from coopuq.checks import describe
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.io import atomic_write
from coopuq.jobs.predict import TRAINED_AS
from coopuq.models.checkpoint import load_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.report.fig4_panel import Fig4Column, fig4_figure, uncertainty_meaning
from coopuq.report.table1 import collect


def _jobs(sweep_dir: Path) -> dict[str, dict]:
    return {job["fusion"]: job for job in collect(sweep_dir)}


def _checked(job: dict) -> dict:
    """The fields of a predict job's metrics.json that Fig. 4 reads, checked: a value of the
    wrong type (a number for a path, garbage for the predictor) is a one-line ValueError."""
    where = job.get("_path", "metrics.json")
    for name, kind in (("checkpoint", str), ("dataset", str), ("predictor", dict)):
        if not isinstance(job.get(name), kind):
            what = "a path" if kind is str else "a mapping of predictor options"
            raise ValueError(f"{where}: {name} must be {what}, got {describe(job.get(name))}")
    if job.get("fusion") not in TRAINED_AS:
        raise ValueError(f"{where}: fusion must be one of {sorted(TRAINED_AS)}")
    try:
        PredictorConfig(**job["predictor"])
    except TypeError as err:
        raise ValueError(f"{where}: predictor: {err}") from None
    return job


def pick_window(ds: WindowDataset, rng: np.random.Generator, tries: int = 200) -> int:
    """A test window with neighbours and much occupancy that the ego robot does not see."""
    best, score = 0, -1.0
    for k in rng.choice(len(ds), size=min(tries, len(ds)), replace=False):
        item = ds[int(k)]
        if item["neighbor_mask"].sum() == 0:
            continue
        hidden = float(((item["future"][0] > 0.5) & (item["past"][-1] < 0.5)).sum())
        if hidden > score:
            best, score = int(k), hidden
    return best


@torch.inference_mode()
def fig4(
    none_job: dict,
    coop_job: dict,
    out: Path,
    window: int | None = None,
    samples: int = 8,
    seed: int = 0,
) -> Path:
    """Render the panel for one test window (chosen automatically when `window` is None)."""
    none_job, coop_job = _checked(none_job), _checked(coop_job)
    root = Path(coop_job["dataset"])
    cfg_none = PredictorConfig(**none_job["predictor"])
    cfg_coop = PredictorConfig(**coop_job["predictor"])
    # `checkpoint` comes from a metrics.json: loaded weights-only, so it cannot run code
    base = load_predictor(Path(none_job["checkpoint"]), cfg_none, "none")
    trained_as = TRAINED_AS[coop_job["fusion"]]
    coop_train = load_predictor(Path(coop_job["checkpoint"]), cfg_coop, trained_as)
    fusion = coop_job["fusion"]
    aggregate = "uncertainty" if fusion in ("early", "late") else "none"
    coop = CooperativePredictor(cfg_coop, fusion, aggregate)
    coop.load_state_dict(coop_train.state_dict())
    coop.eval()
    past, future = cfg_coop.past, cfg_coop.future
    own = WindowDataset(root, "test", WindowConfig(fusion="none", past=past, future=future))
    shared = WindowDataset(
        root,
        "test",
        WindowConfig(fusion=fusion, past=past, future=future, neighbor_windows=aggregate != "none"),
    )
    if window is not None and not 0 <= window < len(shared):
        raise ValueError(
            f"--window {window}: the test split of {root} has {len(shared)} windows "
            f"(0 to {len(shared) - 1})"
        )
    k = window if window is not None else pick_window(shared, np.random.default_rng(seed))
    torch.manual_seed(seed)
    a = base({key: v[None] for key, v in own[k].items()}, samples=samples)
    b = coop({key: v[None] for key, v in shared[k].items()}, samples=samples)
    item = shared[k]
    steps = sorted({0, future - 1})

    def column(title: str, kind: str, maps, *made_by: str) -> Fig4Column:
        label = uncertainty_meaning(*made_by) if made_by else ""
        return Fig4Column(title, kind, [np.asarray(maps[s]) for s in steps], label)

    columns = [
        column("ground truth", "occupancy", item["future"]),
        column("no cooperation", "occupancy", a["pred"][0]),
        column(f"{fusion} + {aggregate}", "occupancy", b["pred"][0]),
        column("uncertainty, none", "uncertainty", a["uncertainty"][0], "none", "none"),
        column(f"uncertainty, {fusion}", "uncertainty", b["uncertainty"][0], fusion, aggregate),
    ]
    s, e, i, t = (int(v) for v in item["index"])
    res = shared.cfg.resolution
    size = item["past"].shape[-1] * res
    fig = fig4_figure(
        "past input at t, fused" if fusion == "early" else "past input at t (own scan)",
        np.asarray(item["past"][-1]),
        steps,
        columns,
        res,
        f"test window {k} (shard {s}, episode {e}, robot {i}, t = {t / 10:.1f} s): "
        f"{size:g} m × {size:g} m around the ego robot (red triangle, pointing forward, +x)",
    )
    out = Path(out)
    with atomic_write(out, owner="report") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    import matplotlib.pyplot as plt  # after fig4_figure chose the Agg backend

    plt.close(fig)
    return out


def fig4_from_sweep(sweep_dir: Path, window: int | None = None) -> Path | None:
    """fig4.png in `sweep_dir` from its `none` job and its best cooperative job (early > late)."""
    jobs = _jobs(sweep_dir)
    coop = jobs.get("early") or jobs.get("late") or jobs.get("middle")
    if "none" not in jobs or coop is None:
        return None
    return fig4(jobs["none"], coop, Path(sweep_dir) / "fig4.png", window=window)
