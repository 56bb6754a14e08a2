"""`python -m coopuq.report SWEEP_DIR [--window N]`: rebuild Table I and Fig. 4 from a sweep."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m coopuq.report", description=__doc__)
    p.add_argument("sweep_dir", type=Path)
    p.add_argument("--window", type=int, default=None, help="test window for Fig. 4")
    p.add_argument("--no-figure", action="store_true")
    args = p.parse_args(argv)
    if not args.sweep_dir.is_dir():
        print(f"coopuq.report: error: {args.sweep_dir}: no such directory", file=sys.stderr)
        return 2
    try:
        return _report(args)
    except (ValueError, OSError) as err:  # checkpoints are loaded weights-only: CheckpointError
        print(f"coopuq.report: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("coopuq.report: interrupted", file=sys.stderr)
        return 130


def _report(args: argparse.Namespace) -> int:
    from coopuq.report.table1 import write_table1

    paths = write_table1(args.sweep_dir)
    if not paths:
        print(
            f"coopuq.report: error: {args.sweep_dir}: no prediction metrics.json found",
            file=sys.stderr,
        )
        return 2
    for path in paths:
        print(f"wrote {path}")
    if not args.no_figure:
        from coopuq.report.figures import fig4_from_sweep

        fig = fig4_from_sweep(args.sweep_dir, window=args.window)
        print(f"wrote {fig}" if fig else "no figure: the sweep needs a none and a cooperative job")
    return 0


if __name__ == "__main__":
    sys.exit(main())
