"""How far a sweep is and when it should end: one line after every job of a multirun.

Hydra's basic launcher runs the jobs of `-m fusion=early,late,none` one after another in this
process; after each, the report callback prints

    sweep    job 1/3 done (fusion=early) in 19.2 min; 19.2 min so far, about 38 min to go

The estimate is the mean wall time of the jobs done so far times the jobs left: it knows
nothing of how the jobs differ (the no-cooperation job of `make demo` comes last and reuses
the predictors the late-fusion job trained, so the estimate after the first job runs long).
Within a job every long stage has a progress bar with its own ETA. Other launchers (joblib,
submitit) run jobs in other processes or machines, where the callback cannot see the sweep,
so it stays silent there.
"""

from __future__ import annotations

import math

from hydra.core.override_parser.overrides_parser import OverridesParser


def sweep_plan(
    overrides: list[str], params: dict[str, str] | None = None
) -> tuple[int | None, tuple[str, ...]]:
    """The number of jobs of a basic sweep (the product of the lengths of its sweeps) and the
    keys it sweeps.

    overrides: the command line's (`fusion=early,late,none`, `rl.seed=range(3)`); params: the
    config's `hydra.sweeper.params` ({key: "a,b"}), which a command-line override of the same
    key replaces. (None, ()) when an override cannot be parsed (the sweep is then not
    counted)."""
    lines = {}
    for key, value in (params or {}).items():
        lines[str(key)] = f"{key}={value}"
    parser = OverridesParser.create()
    try:
        for override in parser.parse_overrides(list(overrides)):
            lines[override.key_or_group] = override.input_line
        total, keys = 1, []
        for override in parser.parse_overrides(list(lines.values())):
            if override.is_sweep_override():
                total *= len(list(override.sweep_string_iterator()))
                keys.append(override.key_or_group)
    except Exception:  # noqa: BLE001 - a grammar Hydra accepts and we do not: no count
        return None, ()
    return total, tuple(keys)


def job_name(task: list[str], swept: tuple[str, ...]) -> str:
    """A job by the values of the swept keys among its overrides (`fusion=early`)."""
    chosen = [line for line in task if line.split("=", 1)[0].lstrip("+~") in swept]
    return ", ".join(chosen) or ", ".join(task) or "no overrides"


def pace_line(done: int, total: int | None, job_s: float, elapsed_s: float, name: str) -> str:
    """The line printed after job `done` of `total` (its name, e.g. `fusion=early`), which took
    job_s seconds, elapsed_s since the sweep started."""
    head = f"sweep    job {done}/{total if total else '?'} done ({name}) in {_minutes(job_s)}"
    head += f"; {_minutes(elapsed_s)} so far"
    if not total or done >= total:
        return head
    left = (total - done) * elapsed_s / done
    return f"{head}, about {_minutes(left)} to go"


def _minutes(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "? min"
    minutes = seconds / 60.0
    return f"{minutes:.1f} min" if minutes < 10 else f"{minutes:.0f} min"
