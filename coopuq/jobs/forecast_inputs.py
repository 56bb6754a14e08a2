"""What job=forecast reads and where it writes, checked before the predictor is built.

The input is a dataset directory (one with index.json: its `split`'s episode) or a recording
read through the importer in memory (coopuq.data.importer for one robot, team_import for
several: `forecast.topics` with more than one topic, or `forecast.frame`); nothing is written
for it. The output must be a .mcap file in a directory that exists or can be made.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from coopuq.data.build import INDEX
from coopuq.data.importer import ImportOptions, recording_episodes
from coopuq.data.inspect import find_episode
from coopuq.data.schema import BeamLayout, EpisodeData
from coopuq.data.team_import import TeamOptions, robot_sources, team_episodes

if TYPE_CHECKING:
    from coopuq.jobs.forecast import ForecastConfig

__all__ = ["check_out", "load_episode"]


def check_out(path: Path) -> Path:
    """`path` as an absolute path if a new .mcap can be written there; ValueError if not."""
    path = Path(os.path.abspath(path))
    if path.suffix != ".mcap":
        raise ValueError(f"forecast.out {path}: must name a .mcap file")
    if path.is_dir():
        raise ValueError(f"forecast.out {path}: is a directory; name the .mcap file to write")
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ValueError(f"forecast.out {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ValueError(f"forecast.out {path}: {ancestor} is not writable")
    return path


def load_episode(fc: ForecastConfig, past: int, future: int) -> tuple[EpisodeData, BeamLayout, str]:
    """(episode, its beam layout, where it comes from) of `forecast.input`."""
    path = Path(fc.input)
    if not path.exists():
        raise FileNotFoundError(f"forecast.input {path}: no such recording or dataset")
    if path.is_dir() and (path / INDEX).is_file():
        ep, layout = find_episode(path, fc.episode, fc.split)
        source = f"dataset {path}, split {fc.split}, episode {fc.episode}"
    else:
        opts = ImportOptions(
            topic=fc.topics[0] if len(fc.topics) == 1 and fc.frame is None else None,
            odom=fc.odom,
            static=fc.static,
            past=past,
            future=future,
        )
        if len(fc.topics) > 1 or fc.frame is not None:
            team = TeamOptions(frame=fc.frame)
            rec = team_episodes(robot_sources([path], fc.topics, team), opts, team)
        else:
            rec = recording_episodes(path, opts)
        if fc.episode >= len(rec.episodes):
            raise ValueError(
                f"forecast.episode={fc.episode}: {path} imports as episodes "
                f"0..{len(rec.episodes) - 1}"
            )
        ep, layout = rec.episodes[fc.episode], rec.layout
        poses = f"tf {fc.frame}" if fc.frame is not None else opts.pose_source
        source = f"recording {path}, episode {fc.episode} (poses: {poses})"
    bad = [r for r in fc.robots if r >= ep.num_robots]
    if bad:
        raise ValueError(f"forecast.robots {bad}: the episode has robots 0..{ep.num_robots - 1}")
    return ep, layout, source
