"""`python -m coopuq.report.forecast_preview FILE.mcap --out PNG [--robot 0] [--time S]`.

A preview of a job=forecast MCAP arranged as the shipped Foxglove layout
(docs/foxglove/forecast_layout.json) arranges it, drawn with matplotlib from the file itself
(read back with the mcap reader): the scan over the forecast for t+1, the forecast for t+h,
the uncertainty (eq. 9) for t+1, the observed future for t+1, all in the robot's frame with
the turbo colour map on [0, 1], and the SSIM/IoU plot over time with the shown step marked.
It is NOT a Foxglove screenshot, and says so on the image.
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

__all__ = ["main", "read_robot", "render_preview"]


def read_robot(path: Path, robot: int) -> dict[str, list]:
    """{quantity: [(log time s, message), ...]} of robot's scan and forecast channels."""
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    wanted = {
        f"/robot_{robot}/{q}": q for q in ("scan", "forecast", "uncertainty", "observed", "scores")
    }
    out: dict[str, list] = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(topics=list(wanted)):
            out[wanted[channel.topic]].append((message.log_time * 1e-9, decoded))
    if not out["forecast"]:
        raise ValueError(f"{path}: no /robot_{robot}/forecast messages (a job=forecast MCAP?)")
    return out


def grid_layers(grid) -> tuple[np.ndarray, list[str], float]:
    """(F, S, S) layers, their field names and the cell size of a float32 foxglove.Grid."""
    rows = len(grid.data) // grid.row_stride
    raw = np.frombuffer(grid.data, dtype="<f4").reshape(rows, grid.column_count, -1)
    layers = np.stack([raw[:, :, f.offset // 4] for f in grid.fields])
    return layers, [f.name for f in grid.fields], float(grid.cell_size.x)


def _at(rows: list, time: float):
    """The latest message at or before `time` (Foxglove's playhead), or None."""
    before = [m for t, m in rows if t <= time + 1e-9]
    return before[-1] if before else None


def _scan_points(scan) -> np.ndarray:
    r = np.asarray(scan.ranges, dtype=np.float64)
    a = np.linspace(scan.start_angle, scan.end_angle, r.size)
    hit = np.isfinite(r)
    return np.column_stack([r[hit] * np.cos(a[hit]), r[hit] * np.sin(a[hit])])


def render_preview(path: Path, out: Path, robot: int = 0, time: float | None = None) -> Path:
    """Draw the preview of robot's channels at `time` (s; default: the middle scored step)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_robot(path, robot)
    scored = [t for t, _ in data["scores"]] or [t for t, _ in data["forecast"]]
    time = scored[len(scored) // 2] if time is None else time
    forecast = _at(data["forecast"], time)
    if forecast is None:
        raise ValueError(f"{path}: no forecast of robot_{robot} at or before {time:.2f} s")
    layers, names, cell = grid_layers(forecast)
    half = 0.5 * layers.shape[-1] * cell
    extent = (-half, half, -half, half)
    panels = [
        (f"forecast {names[0]} (scan in white)", layers[0]),
        (f"forecast {names[-1]}", layers[-1]),
    ]
    unc, seen = _at(data["uncertainty"], time), _at(data["observed"], time)
    panels.append((f"uncertainty {names[0]} (eq. 9)", grid_layers(unc)[0][0]))
    observed = grid_layers(seen)[0][0] if seen is not None else None
    fig = plt.figure(figsize=(12, 7.5), dpi=100)
    spec = fig.add_gridspec(2, 4, height_ratios=[1.0, 0.8], width_ratios=[1, 1, 1, 0.05])
    scan = _at(data["scan"], time)
    for k, (title, grid) in enumerate([*panels, (f"observed future {names[0]}", observed)]):
        ax = fig.add_subplot(spec[k // 3, k % 3])
        if grid is None:
            ax.text(0.5, 0.5, "no observed future here", ha="center", transform=ax.transAxes)
        else:
            im = ax.imshow(grid, origin="lower", extent=extent, cmap="turbo", vmin=0, vmax=1)
        if k == 0 and scan is not None:
            pts = _scan_points(scan)
            ax.scatter(pts[:, 0], pts[:, 1], s=2, c="white")
        ax.set(xlim=extent[:2], ylim=extent[2:], title=title, xlabel="x (m, forward)")
        if k % 3 == 0:
            ax.set_ylabel("y (m, left)")
        ax.set_aspect("equal")
    fig.colorbar(im, cax=fig.add_subplot(spec[0, 3]), label="occupancy / uncertainty")
    ax = fig.add_subplot(spec[1, 1:3])
    if data["scores"]:
        t = np.array([s for s, _ in data["scores"]])
        for field, style in (("ssim", "-"), ("iou", "--")):
            values = np.array([list(getattr(m, field)) for _, m in data["scores"]])
            for k, colour in ((0, "tab:blue"), (values.shape[1] - 1, "tab:orange")):
                label = f"{field.upper()} {names[k]}"
                ax.plot(t, values[:, k], style, color=colour, label=label, lw=1.2)
        ax.axvline(time, color="k", lw=0.8)
        ax.set(ylim=(0, 1), xlabel="time (s)", title="SSIM / IoU per horizon step")
        ax.legend(loc="lower left", fontsize=8, ncol=2)
    fig.suptitle(
        f"{path.name}, robot_{robot} at {time:.1f} s: a preview drawn with matplotlib from the "
        "MCAP, NOT a Foxglove screenshot",
        fontsize=11,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m coopuq.report.forecast_preview")
    p.add_argument("mcap", type=Path, help="a job=forecast MCAP file")
    p.add_argument("--out", type=Path, required=True, help="the PNG to write")
    p.add_argument("--robot", type=int, default=0)
    p.add_argument("--time", type=float, default=None, help="s (default: mid-recording)")
    args = p.parse_args(argv)
    try:
        print(f"wrote {render_preview(args.mcap, args.out, args.robot, args.time)}")
    except (ValueError, OSError) as err:
        print(f"forecast_preview: error: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
