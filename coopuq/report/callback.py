"""A Hydra callback: when a multirun ends, write the report of each kind of job it ran.

Every job writes `metrics.json` with a `"job"` field; `REPORTERS` maps that name to what
reports a sweep of such jobs (Table I and the Fig. 4 panel for `predict`, Table II and Fig. 3
for `navigate`). Jobs with no reporter (`episodes`, `policy`) are skipped.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from coopuq.io import UnsafeFileError, read_json
from coopuq.report.pace import job_name, pace_line, sweep_plan


def report_table1(sweep_dir: Path) -> None:
    """Table I (Markdown, CSV, LaTeX) and the Fig. 4 panel from the sweep's predict jobs."""
    from coopuq.report.table1 import write_table1

    try:
        paths = write_table1(sweep_dir)
    except (ValueError, OSError) as err:
        print(f"table    skipped: {err}")
        return
    if not paths:
        return
    for p in paths:
        print(f"table    {p}")
    print((sweep_dir / "table1.md").read_text())
    try:
        from coopuq.report.figures import fig4_from_sweep

        fig = fig4_from_sweep(sweep_dir)
        if fig is not None:
            print(f"figure   {fig}")
    except (ValueError, OSError) as err:  # a refused checkpoint is a CheckpointError
        print(f"figure   skipped: {err}")


def report_table2(sweep_dir: Path) -> None:
    """Table II (Markdown, CSV, LaTeX) and Fig. 3 from the sweep's navigate jobs."""
    from coopuq.report.fig3 import write_fig3
    from coopuq.report.table2 import write_table2

    try:
        paths = write_table2(sweep_dir)
    except (ValueError, OSError) as err:
        print(f"table    skipped: {err}")
        return
    for p in paths:
        print(f"table    {p}")
    if paths:
        print((sweep_dir / "table2.md").read_text())
    try:
        fig = write_fig3(sweep_dir, skipped=lambda line: None)  # write_table2 said it
        if fig is not None:
            print(f"figure   {fig}")
    except (ValueError, OSError) as err:
        print(f"figure   skipped: {err}")
    try:
        from coopuq.report.fig5_sweep import fig5_from_sweep

        fig = fig5_from_sweep(sweep_dir)
        if fig is not None:
            print(f"figure   {fig}")
    except (ValueError, OSError, KeyError) as err:
        print(f"figure   fig5 skipped: {err}")


REPORTERS: dict[str, Callable[[Path], None]] = {
    "predict": report_table1,
    "navigate": report_table2,
}


def scan_jobs(sweep_dir: Path) -> tuple[list[str], list[tuple[Path, str]]]:
    """The `"job"` names of the metrics.json files under `sweep_dir`, sorted, and the files
    left out (not readable, not JSON, no `"job"` field), each with why."""
    names, bad = set(), []
    for path in sorted(Path(sweep_dir).rglob("metrics.json")):
        try:
            data = read_json(path, what="metrics.json")
        except OSError as err:
            bad.append((path, f"not readable ({type(err).__name__})"))
            continue
        except UnsafeFileError as err:
            bad.append((path, str(err).removeprefix(f"{path}: ")))
            continue
        except ValueError as err:  # UnicodeDecodeError, JSONDecodeError, absurd nesting
            bad.append((path, f"not valid JSON ({type(err).__name__})"))
            continue
        if isinstance(data, dict) and isinstance(data.get("job"), str):
            names.add(data["job"])
        else:
            bad.append((path, 'no "job" field'))
    return sorted(names), bad


def jobs_in(sweep_dir: Path) -> list[str]:
    """The `"job"` names of the metrics.json files under `sweep_dir`, sorted; a file that
    cannot be read or names no job is reported in one line and left out."""
    names, bad = scan_jobs(sweep_dir)
    for path, why in bad:
        print(f"report   skipped {path}: {why}")
    return names


def report_sweep(sweep_dir: Path) -> list[str]:
    """Run the reporter of every kind of job the sweep holds; returns the kinds reported."""
    reported = [job for job in jobs_in(sweep_dir) if job in REPORTERS]
    for job in reported:
        REPORTERS[job](Path(sweep_dir))
    return reported


class ReportCallback(Callback):
    """Reports the sweep when it ends; under the basic launcher also prints its pace after
    every job (coopuq.report.pace)."""

    def __init__(self) -> None:
        self._total: int | None = None
        self._swept: tuple[str, ...] = ()
        self._sweep_start = self._job_start = None
        self._done = 0

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        if "BasicLauncher" not in str(config.hydra.launcher.get("_target_", "")):
            return
        params = config.hydra.sweeper.get("params") or {}
        overrides = list(config.hydra.overrides.task)
        self._total, self._swept = sweep_plan(overrides, {k: str(v) for k, v in params.items()})
        self._sweep_start = time.perf_counter()

    def on_job_start(self, config: DictConfig, **kwargs) -> None:
        self._job_start = time.perf_counter()

    def on_job_end(self, config: DictConfig, job_return, **kwargs) -> None:
        if self._sweep_start is None or self._job_start is None:
            return
        self._done += 1
        now = time.perf_counter()
        name = job_name(list(config.hydra.overrides.task), self._swept)
        print(
            pace_line(self._done, self._total, now - self._job_start, now - self._sweep_start, name)
        )

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        report_sweep(Path(config.hydra.sweep.dir))
