"""Fig. 4-style panel: ground truth, forecast without and with cooperation, uncertainty."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.io import atomic_write
from coopuq.jobs.predict import TRAINED_AS
from coopuq.models.checkpoint import load_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.report.table1 import collect


def _jobs(sweep_dir: Path) -> dict[str, dict]:
    return {job["fusion"]: job for job in collect(sweep_dir)}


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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    k = window if window is not None else pick_window(shared, np.random.default_rng(seed))
    torch.manual_seed(seed)
    a = base({key: v[None] for key, v in own[k].items()}, samples=samples)
    b = coop({key: v[None] for key, v in shared[k].items()}, samples=samples)
    item = shared[k]
    steps = sorted({0, future - 1})
    panels = [
        ("past input (t, fused)" if fusion == "early" else "past input (t)", item["past"][-1]),
        *[(f"ground truth t+{s + 1}", item["future"][s]) for s in steps],
        *[(f"no cooperation t+{s + 1}", a["pred"][0, s]) for s in steps],
        *[(f"{fusion} + {aggregate} t+{s + 1}", b["pred"][0, s]) for s in steps],
        *[(f"uncertainty (coop) t+{s + 1}", b["uncertainty"][0, s]) for s in steps],
        *[(f"uncertainty (none) t+{s + 1}", a["uncertainty"][0, s]) for s in steps],
    ]
    cols = 1 + len(steps)
    rows = int(np.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3 * cols, 3 * rows))
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (title, grid) in zip(axes.ravel(), panels, strict=False):
        cmap = "magma" if title.startswith("uncertainty") else "gray_r"
        ax.imshow(np.asarray(grid), origin="lower", cmap=cmap, vmin=0, vmax=1)
        ax.plot([grid.shape[1] / 2 - 0.5], [grid.shape[0] / 2 - 0.5], "r^", ms=6)
        ax.set_title(title, fontsize=9)
    s, e, i, t = (int(v) for v in item["index"])
    fig.suptitle(
        f"test window {k} (shard {s}, episode {e}, robot {i}, t = {t / 10:.1f} s); "
        "ego robot at the centre, x forward to the right"
    )
    fig.tight_layout()
    out = Path(out)
    with atomic_write(out, owner="report") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out


def fig4_from_sweep(sweep_dir: Path, window: int | None = None) -> Path | None:
    """fig4.png in `sweep_dir` from its `none` job and its best cooperative job (early > late)."""
    jobs = _jobs(sweep_dir)
    coop = jobs.get("early") or jobs.get("late") or jobs.get("middle")
    if "none" not in jobs or coop is None:
        return None
    return fig4(jobs["none"], coop, Path(sweep_dir) / "fig4.png", window=window)
