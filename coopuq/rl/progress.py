"""What training reports: episode outcomes, the per-iteration CSV and the learning curves.

`progress.csv` has one row per iteration (`COLUMNS`); every column but the timing ones is the
same for the same config and seed. On resume the rows after the checkpoint are dropped, so the
file reads as the uninterrupted run's. `learning_curves.png` plots SR, return, cost against ε
and λ over environment steps.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from coopuq.io import write_text_atomic
from coopuq.sim.events import COLLISIONS, EVENTS, GOAL

COLUMNS = (
    "iteration",
    "env_steps",
    "agent_steps",
    "episodes",
    "return",
    "sr",
    "cr",
    "cost",
    "lambda",
    "cost_limit",
    "entropy",
    "kl",
    "clip_fraction",
    "policy_loss",
    "value_loss",
    "cost_value_loss",
    "lr",
    "agent_steps_per_s",
    "robot_s_per_s",  # simulated robot-seconds per wall-second (agent-steps/s × k · dt)
    "wall_s",
)
TIMING = ("agent_steps_per_s", "robot_s_per_s", "wall_s")
_GOAL, _COLLISIONS = EVENTS.index(GOAL), [EVENTS.index(c) for c in COLLISIONS]


class EpisodeTracker:
    """Per-robot returns of the running episodes, and the outcomes of those that ended."""

    def __init__(self, num_envs: int, num_robots: int):
        self.returns = np.zeros((num_envs, num_robots))
        self.finished: list[tuple[int, float]] = []  # (event index, return) per robot

    def record(self, rewards, acted, terminated, truncated, events) -> None:
        """One step: rewards (E, R) of the robots that acted (E, R bool); a robot whose
        episode ended (terminated or truncated) adds its outcome and starts from 0."""
        self.returns += np.where(acted, rewards, 0.0)
        ended = acted & (terminated | truncated)
        for e, r in zip(*np.nonzero(ended), strict=True):
            self.finished.append((int(events[e, r]), float(self.returns[e, r])))
            self.returns[e, r] = 0.0

    def reset_running(self) -> None:
        """Envs were reset (a checkpoint boundary): the cut episodes are not outcomes."""
        self.returns[:] = 0.0

    def summary(self) -> dict:
        """episodes, mean return, SR and CR of the robots whose episode ended; then clears."""
        done, self.finished = self.finished, []
        if not done:
            return {"episodes": 0, "return": math.nan, "sr": math.nan, "cr": math.nan}
        events = np.array([e for e, _ in done])
        return {
            "episodes": len(done),
            "return": float(np.mean([r for _, r in done])),
            "sr": float(np.mean(events == _GOAL)),
            "cr": float(np.mean(np.isin(events, _COLLISIONS))),
        }


def read_rows(path: Path) -> list[dict]:
    """The rows of a progress.csv as dicts of strings ([] if there is none)."""
    if not Path(path).is_file():
        return []
    with Path(path).open(newline="") as f:
        return list(csv.DictReader(f))


class ProgressLog:
    """progress.csv in `out_dir`, appended one row per iteration."""

    def __init__(self, out_dir: Path, resume_after: int | None = None):
        self.path = Path(out_dir) / "progress.csv"
        kept = [r for r in self.rows() if int(r["iteration"]) <= (resume_after or 0)]
        if resume_after is None:
            kept = []
        lines = [",".join(COLUMNS)] + [",".join(r[c] for c in COLUMNS) for r in kept]
        write_text_atomic(self.path, "\n".join(lines) + "\n", owner="progress")

    def rows(self) -> list[dict]:
        return read_rows(self.path)

    def append(self, row: dict) -> None:
        with self.path.open("a") as f:
            f.write(",".join(_format(row.get(c)) for c in COLUMNS) + "\n")


def _format(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def pooled_mean(values: np.ndarray, episodes: np.ndarray, window: int) -> np.ndarray:
    """A per-iteration mean over the episodes that ended in it (SR, CR, return) pooled over
    the last `window` iterations (Σ value·episodes / Σ episodes), NaN where none ended:
    (I,) → (I,). A handful of episodes end per iteration, so a raw rate jumps between 0 and 1."""
    values, episodes = np.asarray(values, float), np.asarray(episodes, float)
    known = np.isfinite(values) & (episodes > 0)
    ended = np.where(known, episodes, 0.0)
    hits = np.where(known, values * episodes, 0.0)
    kernel = np.ones(window)
    total = np.convolve(ended, kernel)[: len(ended)]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, np.convolve(hits, kernel)[: len(hits)] / total, np.nan)


def _say(ax, text: str) -> None:
    """A note across an empty panel (what it would show is not there yet)."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.3")


def plot_learning_curves(rows: list[dict], path: Path, title: str, window: int = 10) -> Path:
    """SR and return, and cost against ε with λ, over environment steps (PNG); rates and
    return also pooled over the last `window` iterations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def column(name):
        return np.array([float(r[name]) if r.get(name) not in ("", None) else np.nan for r in rows])

    steps = column("env_steps")
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    episodes = column("episodes")
    for name, color in (("sr", "tab:blue"), ("cr", "tab:orange")):
        rate = column(name)
        axes[0].plot(steps, rate, marker=".", ls="", color=color, alpha=0.35)
        pooled = pooled_mean(rate, episodes, window)
        axes[0].plot(steps, pooled, color=color, lw=2, label=f"{name.upper()}, last {window} it.")
    axes[0].set(ylim=(-0.02, 1.02), title="episodes ended (dots: per iteration)", ylabel="rate")
    axes[0].legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    if not np.isfinite(column("sr")).any():
        _say(axes[0], "no episode has ended yet")
    ret = column("return")
    axes[1].plot(steps, ret, marker=".", ls="", color="tab:green", alpha=0.35)
    axes[1].plot(steps, pooled_mean(ret, episodes, window), color="tab:green", lw=2)
    axes[1].set(title=f"episode return per robot (line: last {window} it.)", ylabel="return")
    if not np.isfinite(ret).any():
        _say(axes[1], "no episode has ended yet")
    cost = column("cost")
    axes[2].plot(steps, cost, marker=".", color="tab:red", label="cost per step")
    if not np.isfinite(cost).any():
        _say(axes[2], "no forecast, no cost\n(perception observation, MAPPO)")
    limit = column("cost_limit")
    if np.isfinite(limit).any():
        axes[2].plot(steps, limit, ls="--", color="k", label="ε")
    axes[2].set(title="cost (eq. 12) and λ", ylabel="cost per step")
    lam = column("lambda")
    handles, labels = axes[2].get_legend_handles_labels()
    if np.isfinite(lam).any():
        twin = axes[2].twinx()
        (line,) = twin.plot(steps, lam, color="tab:purple", label="λ (right axis)")
        handles, labels = [*handles, line], [*labels, line.get_label()]
        # upright: turned, λ reads as "<"
        twin.set_ylabel("λ", color="tab:purple", rotation=0, labelpad=8)
    # the keys sit under the panels, where they cover no curve
    axes[2].legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3,
                   frameon=False)  # fmt: skip
    for ax in axes:
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    tmp = Path(path).with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")  # the twin axis' label stays inside
    plt.close(fig)
    tmp.replace(path)
    return Path(path)
