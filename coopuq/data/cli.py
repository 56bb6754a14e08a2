"""`coopuq-dataset`: build, info, verify, export and import datasets.

    coopuq-dataset build [scale=demo] [out=DIR] [seed=0] [workers=2] [key=value ...]
                         (dataset.KEY=VALUE: the dataset options of `coopuq`, e.g.
                          dataset.steps=400, scenario@dataset.env=test)
    coopuq-dataset info DIR
    coopuq-dataset verify DIR
    coopuq-dataset export DIR --episode N [--split SPLIT] [--out FILE.mcap]
    coopuq-dataset import RECORDING [RECORDING ...] --out DIR [--topic TOPIC ...]
                          [--odom TOPIC | --tf PARENT:CHILD | --frame FRAME | --static
                           | --scan-matching] [--initial-pose X,Y,THETA ...] [--max-gap SECONDS]

Several `--topic`s, `--frame` or several recordings import several robots into one dataset
(coopuq.data.team_import); `export` writes runs/export/<dataset>-<split>-<episode>.mcap unless
`--out` names the file.

User errors print one line `coopuq-dataset: error: ...` and exit with status 2 (a file that
cannot be read or written is named); Ctrl-C prints one line and exits with 130.
`export` replaces an existing .mcap file atomically and refuses a directory.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _compose_build(overrides: list[str]):
    from coopuq.data.build_config import compose_build

    return compose_build(overrides)


def cmd_build(args) -> int:
    from coopuq.data.build import build_dataset

    cfg = _compose_build(args.overrides)
    index = build_dataset(cfg.dataset, Path(cfg.out_dir), workers=cfg.workers)
    for split, s in index["splits"].items():
        print(f"{split:5s} {s['episodes']:5d} episodes {s['samples']:9d} samples")
    print(f"dataset {cfg.out_dir}")
    return 0


def cmd_info(args) -> int:
    from coopuq.data.inspect import info

    print(info(Path(args.dir)))
    return 0


def cmd_verify(args) -> int:
    from coopuq.data.inspect import verify

    problems = verify(Path(args.dir))
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        return 1
    print(f"{args.dir}: ok")
    return 0


def _export_path(args) -> Path:
    """--out, or runs/export/<dataset>-<split>-<episode>.mcap under the current directory."""
    if args.out is not None:
        return Path(args.out)
    split = args.split or "auto"
    name = Path(args.dir).resolve().name or "dataset"
    return Path("runs") / "export" / f"{name}-{split}-{args.episode:05d}.mcap"


def cmd_export(args) -> int:
    from coopuq.data.inspect import export_episode

    path = export_episode(Path(args.dir), args.episode, _export_path(args), split=args.split)
    print(f"wrote {path}")
    return 0


def _pose(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,THETA (metres, radians), got {text!r}")
    return values


def cmd_import(args) -> int:
    from coopuq.data.importer import ImportOptions, import_recording

    topics = tuple(args.topic or ())
    team = len(args.recording) > 1 or len(topics) > 1 or args.frame or args.initial_pose
    opts = ImportOptions(
        topic=None if team or not topics else topics[0],
        odom=args.odom,
        tf=args.tf,
        static=args.static,
        split=args.split,
        max_gap=args.max_gap,
    )
    recordings = [Path(r) for r in args.recording]
    if team:
        from coopuq.data.team_import import TeamOptions, import_team

        team_opts = TeamOptions(frame=args.frame, initial_poses=tuple(args.initial_pose or ()))
        index = import_team(recordings, Path(args.out), opts, topics, team_opts)
    else:
        index = import_recording(recordings[0], Path(args.out), opts)
    s = index["splits"][opts.split]
    print(f"imported {s['episodes']} episode(s), {s['samples']} samples into {args.out}")
    return 0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="coopuq-dataset", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="verb", required=True)
    b = sub.add_parser(
        "build", help="simulate a dataset (Hydra overrides: scale=, out=, seed=, dataset.*=)"
    )
    b.add_argument("overrides", nargs="*")
    b.set_defaults(run=cmd_build)
    for name, fn, text in (
        ("info", cmd_info, "counts, sizes, scenarios, schema"),
        ("verify", cmd_verify, "checksums, schema, shapes, value ranges"),
    ):
        s = sub.add_parser(name, help=text)
        s.add_argument("dir")
        s.set_defaults(run=fn)
    e = sub.add_parser("export", help="one episode as MCAP for Foxglove")
    e.add_argument("dir")
    e.add_argument("--episode", type=int, required=True)
    e.add_argument("--split", default=None, help="default: test if present, else train")
    e.add_argument(
        "--out", default=None, help="default: runs/export/<dataset>-<split>-<episode>.mcap"
    )
    e.set_defaults(run=cmd_export)
    i = sub.add_parser("import", help="a ROS 1/2 bag or MCAP as a dataset")
    i.add_argument("recording", nargs="+", help="one recording, or one per robot")
    i.add_argument("--out", required=True)
    i.add_argument(
        "--topic",
        action="append",
        help="a LaserScan topic; repeat it for several robots (default: the only one; with "
        "--frame every LaserScan topic)",
    )
    pose = i.add_mutually_exclusive_group()
    pose.add_argument("--odom", default=None, help="nav_msgs/Odometry topic for the poses")
    pose.add_argument("--tf", default=None, metavar="PARENT:CHILD", help="poses from /tf")
    pose.add_argument(
        "--frame",
        default=None,
        help="a common TF frame (map, odom, world): each robot's pose is TF FRAME -> its scans' "
        "frame",
    )
    pose.add_argument("--static", action="store_true", help="a fixed sensor")
    pose.add_argument(
        "--scan-matching",
        action="store_true",
        help="2-D ICP between scans (the default without odometry)",
    )
    i.add_argument(
        "--initial-pose",
        type=_pose,
        action="append",
        metavar="X,Y,THETA",
        help="each robot's first pose in a shared frame, one per robot, in order",
    )
    i.add_argument("--split", default="test", choices=["train", "val", "test"])
    i.add_argument(
        "--max-gap",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="a longer gap (or a jump back) in the scans' clock starts a new episode (1.0)",
    )
    i.set_defaults(run=cmd_import)
    return p


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"coopuq-dataset: warning: {message}", file=sys.stderr)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def main(argv: list[str] | None = None) -> int:
    import warnings

    warnings.showwarning = _show_warning
    args = parser().parse_args(argv)
    try:
        return args.run(args)
    except ValueError as err:
        print(f"coopuq-dataset: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except OSError as err:
        from coopuq.io import os_error_line

        print(f"coopuq-dataset: error: {os_error_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("coopuq-dataset: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
