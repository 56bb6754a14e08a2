"""`python -m coopuq.report SWEEP_DIR [--window N] [--no-figure]`: rebuild a sweep's report.

Table I and Fig. 4 from its prediction jobs (`job=predict`), Table II and Fig. 3 from its
navigation jobs (`job=navigate`), whichever it holds; an error when it holds neither.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m coopuq.report", description=__doc__)
    p.add_argument("sweep_dir", type=Path, help="a run or multirun directory (searched deeply)")
    p.add_argument("--window", type=int, default=None, help="test window for Fig. 4")
    p.add_argument("--no-figure", action="store_true", help="tables only: no Fig. 4, no Fig. 3")
    args = p.parse_args(argv)
    if not args.sweep_dir.is_dir():
        print(f"coopuq.report: error: {args.sweep_dir}: no such directory", file=sys.stderr)
        return 2
    try:
        return _report(args)
    except KeyboardInterrupt:
        print("coopuq.report: interrupted", file=sys.stderr)
        return 130


def _run(part) -> bool:
    """Run one part of the report; False (after one line on stderr) when it fails."""
    try:
        part()
    except (ValueError, OSError) as err:  # checkpoints are loaded weights-only: CheckpointError
        print(f"coopuq.report: error: {err}", file=sys.stderr)
        return False
    return True


def _report(args: argparse.Namespace) -> int:
    from coopuq.report.callback import scan_jobs

    names, bad = scan_jobs(args.sweep_dir)
    kinds = set(names) & {"predict", "navigate"}
    if not kinds:
        left_out = "; ".join(f"{path}: {why}" for path, why in bad[:3])
        more = f" (and {len(bad) - 3} more)" if len(bad) > 3 else ""
        print(
            f"coopuq.report: error: {args.sweep_dir}: no prediction or navigation "
            "metrics.json found" + (f"; left out {left_out}{more}" if bad else ""),
            file=sys.stderr,
        )
        return 2
    for path, why in bad:
        print(f"report   skipped {path}: {why}")
    ok = True
    if "predict" in kinds:
        ok &= _run(lambda: _prediction(args))
    if "navigate" in kinds:
        ok &= _run(lambda: _navigation(args))
    return 0 if ok else 2


def _prediction(args: argparse.Namespace) -> None:
    from coopuq.report.table1 import write_table1

    for path in write_table1(args.sweep_dir):
        print(f"wrote {path}")
    if not args.no_figure:
        from coopuq.report.figures import fig4_from_sweep

        fig = fig4_from_sweep(args.sweep_dir, window=args.window)
        print(f"wrote {fig}" if fig else "no figure: the sweep needs a none and a cooperative job")


def _navigation(args: argparse.Namespace) -> None:
    from coopuq.report.table2 import write_table2

    paths = write_table2(args.sweep_dir)
    for path in paths:
        print(f"wrote {path}")
    if not paths:
        print("no Table II: no navigation job evaluated the test scenario")
    if not args.no_figure:
        from coopuq.report.fig3 import write_fig3

        fig = write_fig3(args.sweep_dir, skipped=lambda line: None)  # write_table2 said it
        print(f"wrote {fig}" if fig else "no Fig. 3: no navigation job ran a Fig. 3 scenario")
        from coopuq.report.fig5_sweep import fig5_from_sweep

        fig = fig5_from_sweep(args.sweep_dir)
        print(f"wrote {fig}" if fig else "no Fig. 5: it needs a no-cooperation and a CoopUQ job")


if __name__ == "__main__":
    sys.exit(main())
