"""The forecast MCAP: an episode as `export` writes it, with every window's forecast beside it.

Per robot i and step t where robot i has a complete past (τ frames), in frame ``robot_i`` (its
ego frame at t, as the window's grids are; docs/conventions.md), at step t's log time:

- ``/robot_<i>/forecast`` (``foxglove.Grid``): the h forecast grids as ONE grid of h float32
  fields ``t+1`` … ``t+h`` (occupancy probability). One message is one forecast, so scrubbing
  never shows horizon steps of different forecasts together, the topic list stays three
  entries per robot, and a 3D panel shows the horizon chosen in its "Color by" field (the
  shipped layout opens t+1 and t+h side by side).
- ``/robot_<i>/uncertainty`` (``foxglove.Grid``): the same h fields of the uncertainty map
  (eq. 9: binary entropy of the M samples' mean / ln 2; eq. 11 with uncertainty fusion).
- ``/robot_<i>/observed`` (``foxglove.Grid``): the observed future grids (the team's future
  scans in the ego frame at t, Table I's labels), where the recording has those h steps.
- ``/robot_<i>/scores`` (``coopuq.ForecastScores``): per horizon step the authors' SSIM (one
  global window per map) and IoU at 0.5 of the forecast against the observed grid (``ssim[k]``
  and ``iou[k]`` for step t+k+1: Foxglove's Plot panel plots ``/robot_0/scores.ssim[0]``).

Beside them: ``/tf``, ``/robot_<i>/pose``, ``/robot_<i>/scan`` and ``/scene`` as in
`export_mcap`. The file is written under a temporary name and renamed when complete.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.writer import Writer

from coopuq.data.export_mcap import EpisodeMessages, grid_message
from coopuq.data.schema import BeamLayout, EpisodeData
from coopuq.io import atomic_write, orphaned_temporaries

__all__ = [
    "SCORES_SCHEMA",
    "WindowForecast",
    "forecast_topics",
    "horizon_fields",
    "write_forecast_mcap",
]

OWNER = "forecast"
SCORES_SCHEMA = "coopuq.ForecastScores"


@dataclass
class WindowForecast:
    """One robot's forecast at one step: (h, S, S) float grids, scores (h,) where observed."""

    robot: int
    forecast: np.ndarray
    uncertainty: np.ndarray
    observed: np.ndarray | None = None
    ssim: np.ndarray | None = None
    iou: np.ndarray | None = None


def horizon_fields(h: int) -> tuple[str, ...]:
    """The grid fields of an h-step forecast: t+1 … t+h."""
    return tuple(f"t+{k}" for k in range(1, h + 1))


def forecast_topics(robot: int) -> dict[str, str]:
    """What robot's forecast channels are called: {quantity: topic}."""
    return {q: f"/robot_{robot}/{q}" for q in ("forecast", "uncertainty", "observed", "scores")}


def _scores_class():
    """coopuq.ForecastScores {timestamp, repeated double ssim, repeated double iou}, built from
    a descriptor (no generated code) in protobuf's default pool, beside Timestamp; the writer
    embeds it in the file like any schema."""
    fdp = descriptor_pb2.FileDescriptorProto(
        name="coopuq/ForecastScores.proto",
        package="coopuq",
        syntax="proto3",
        dependency=["google/protobuf/timestamp.proto"],
    )
    msg = fdp.message_type.add(name="ForecastScores")
    field = descriptor_pb2.FieldDescriptorProto
    msg.field.add(
        name="timestamp",
        number=1,
        type=field.TYPE_MESSAGE,
        type_name=".google.protobuf.Timestamp",
        label=field.LABEL_OPTIONAL,
    )
    for number, name in ((2, "ssim"), (3, "iou")):
        msg.field.add(name=name, number=number, type=field.TYPE_DOUBLE, label=field.LABEL_REPEATED)
    pool = descriptor_pool.Default()  # where Timestamp lives, so the field takes its messages
    try:
        found = pool.FindMessageTypeByName(SCORES_SCHEMA)
    except KeyError:
        pool.Add(fdp)
        found = pool.FindMessageTypeByName(SCORES_SCHEMA)
    return message_factory.GetMessageClass(found)


ForecastScores = _scores_class()


def _window_messages(
    w: WindowForecast, fields: tuple[str, ...], resolution: float, stamp: Timestamp
) -> list[tuple[str, object]]:
    topics = forecast_topics(w.robot)
    out = [
        (topics["forecast"], grid_message(w.forecast, fields, resolution, w.robot, stamp)),
        (topics["uncertainty"], grid_message(w.uncertainty, fields, resolution, w.robot, stamp)),
    ]
    if w.observed is not None:
        out.append(
            (topics["observed"], grid_message(w.observed, fields, resolution, w.robot, stamp))
        )
        scores = ForecastScores(
            timestamp=stamp, ssim=[float(v) for v in w.ssim], iou=[float(v) for v in w.iou]
        )
        out.append((topics["scores"], scores))
    return out


def write_forecast_mcap(
    ep: EpisodeData,
    layout: BeamLayout,
    path: str | os.PathLike[str],
    steps: Iterable[list[WindowForecast]],
    *,
    horizon: int,
    resolution: float = 0.1,
    metadata: dict | None = None,
) -> Path:
    """Write the episode and the forecasts `steps` (one list per step t = 0 … T−1, in order,
    consumed as the file is written) to the MCAP file `path`; returns its path.

    `metadata` (JSON-serialisable) goes into the file as `coopuq.forecast`. An error leaves
    neither a partial file nor the temporary one.
    """
    path = Path(path)
    messages = EpisodeMessages(ep, layout)
    fields = horizon_fields(horizon)
    for tmp in orphaned_temporaries(path, OWNER):
        tmp.unlink(missing_ok=True)
    with atomic_write(path, OWNER) as tmp:
        with open(tmp, "xb") as stream:
            writer = Writer(stream)
            writer.add_metadata("coopuq.episode", messages.metadata())
            info = {k: json.dumps(v, sort_keys=True) for k, v in (metadata or {}).items()}
            writer.add_metadata("coopuq.forecast", {"fields": ",".join(fields), **info})
            count = 0
            for t, windows in enumerate(steps):
                if t >= ep.num_steps:
                    raise ValueError(f"forecasts for more than the episode's {ep.num_steps} steps")
                stamp = messages.stamp(t)
                step = messages.at(t)
                for w in windows:
                    step += _window_messages(w, fields, resolution, stamp)
                messages.write(writer, t, step)
                count += 1
            if count != ep.num_steps:
                raise ValueError(f"forecasts for {count} of the episode's {ep.num_steps} steps")
            writer.finish()
    return path
