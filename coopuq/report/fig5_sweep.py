"""Fig. 5 from a sweep: the same test episode without cooperation and with CoopUQ.

Every navigate job keeps episode 0 of its first scenario (coopuq.jobs.navigate.write_recording:
fig5_episode.json, the world snapshots as plain JSON, and fig5_maps.npz, the ego's forecast
and uncertainty, read with allow_pickle=False: nothing loaded runs code). The left row is the
no-cooperation learned policy (CMARL with uncertainty, fusion none; NavMesh when the sweep has
no such policy), the right row CoopUQ (coopuq, fusion early; else the coopuq policy of late
fusion). Both recorded the same seeded episode, so the rows differ only by the policy.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from coopuq.io import read_bytes, read_json
from coopuq.report.fig4_panel import OWN_UNCERTAINTY, uncertainty_meaning
from coopuq.report.fig5 import EpisodeFrames, write_fig5

LEFT = (("cmarl_uncertainty", "none"), ("prediction", "none"), ("navmesh", "none"))
RIGHT = (("coopuq", "early"), ("coopuq", "late"))
TITLES = {
    ("cmarl_uncertainty", "none"): "no cooperation (CMARL with uncertainty)",
    ("prediction", "none"): "no cooperation (prediction)",
    ("navmesh", "none"): "NavMesh (no cooperation)",
    ("coopuq", "early"): "CoopUQ (early + uncertainty fusion)",
    ("coopuq", "late"): "late + uncertainty fusion",
}
# How each row's policy fuses forecasts (coopuq.rl.config.PolicyConfig.aggregate): CoopUQ by
# uncertainty (its map is eq. 11's), the no-cooperation rows not at all (eq. 9 of the ego's own)
AGGREGATES = {("coopuq", "early"): "uncertainty", ("coopuq", "late"): "uncertainty"}


def uncertainty_label(key: tuple[str, str]) -> str:
    """What the uncertainty map recorded by (method, fusion)'s policy is."""
    return uncertainty_meaning(key[1], AGGREGATES.get(key, "none"))


def recordings(sweep_dir: Path) -> dict[tuple[str, str], Path]:
    """(method, fusion) -> the directory of a navigate job that kept its episode (seed 0
    first, then the lowest seed)."""
    found: dict[tuple[str, str], tuple[int, Path]] = {}
    for path in sorted(Path(sweep_dir).rglob("fig5_episode.json")):
        metrics = path.parent / "metrics.json"
        try:
            data = read_json(metrics, what="metrics.json")
        except (OSError, ValueError):
            continue
        if not isinstance(data, dict) or data.get("job") != "navigate":
            continue
        key = (str(data.get("method")), str(data.get("fusion")))
        seed = data.get("seed") or 0
        if not isinstance(seed, int):
            continue  # reported by table2, which reads the same metrics.json
        if key not in found or seed < found[key][0]:
            found[key] = (seed, path.parent)
    return {k: v for k, (_, v) in found.items()}


def _arrays(value):
    if isinstance(value, dict):
        return {k: _arrays(v) for k, v in value.items()}
    if isinstance(value, list) and value and not isinstance(value[0], (str, dict)):
        try:
            return np.asarray(value, dtype=float)
        except ValueError:
            return [_arrays(v) for v in value]
    return value


MAX_MAPS_BYTES = 256 << 20  # fig5_maps.npz: a 400-step episode's maps are a few MB


def load_frames(directory: Path, title: str, label: str = OWN_UNCERTAINTY) -> EpisodeFrames:
    """The recorded episode in `directory`, ``label`` saying what its uncertainty map is; a
    file that is not one is a one-line ValueError."""
    path = directory / "fig5_episode.json"
    try:
        return _frames(directory, title, read_json(path, what="fig5_episode.json"), label)
    except (KeyError, TypeError, IndexError, AttributeError, ValueError, OSError) as err:
        problem = " ".join(f"{type(err).__name__}: {err}".split())[:120]
        raise ValueError(f"{path}: not a Fig. 5 episode recording ({problem})") from None


def _frames(directory: Path, title: str, data, label: str) -> EpisodeFrames:
    states = []
    for st in data["states"]:
        st = dict(st)
        st["obstacles"] = [np.asarray(o, dtype=float) for o in st["obstacles"]]
        st["robots"] = {k: v if k in ("names", "event") else np.asarray(v, dtype=float)
                        for k, v in st["robots"].items()}  # fmt: skip
        st["robots"]["active"] = st["robots"]["active"].astype(bool)
        st["humans"] = {k: np.asarray(v, dtype=float) for k, v in st["humans"].items()}
        states.append(st)
    forecast = uncertainty = None
    maps = directory / "fig5_maps.npz"
    if maps.is_file():
        raw = read_bytes(maps, MAX_MAPS_BYTES, what="fig5_maps.npz")
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            forecast, uncertainty = z["forecast"], z["uncertainty"]
    extent = float(data.get("grid_extent_m") or 6.4)
    return EpisodeFrames(title, states, forecast, uncertainty, extent, uncertainty_label=label)


def fig5_from_sweep(sweep_dir: Path, fmt: str = "gif") -> Path | None:
    """fig5.<fmt> in `sweep_dir`, or None when it lacks a left or a right recording."""
    found = recordings(sweep_dir)
    left = next((k for k in LEFT if k in found), None)
    right = next((k for k in RIGHT if k in found), None)
    if left is None or right is None:
        return None
    frames = [load_frames(found[k], TITLES[k], uncertainty_label(k)) for k in (left, right)]
    return write_fig5(frames[0], frames[1], Path(sweep_dir) / f"fig5.{fmt}")
