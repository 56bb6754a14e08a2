"""job=forecast: the forecast MCAP read back with the mcap reader, and its bad inputs."""

from __future__ import annotations

import dataclasses
from collections import defaultdict

import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.writer import Writer

from coopuq.data.inspect import find_episode
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.jobs.config import compose
from coopuq.jobs.forecast import step_seed
from coopuq.jobs.registry import run_job
from coopuq.models.checkpoint import save_predictor
from coopuq.models.cooperative import CooperativePredictor
from tests.conftest import REAL_FIXTURES
from tests.dataset_fixtures import shared_tiny

H, S = 5, 64
FIELDS = [f"t+{k}" for k in range(1, H + 1)]
SCHEMAS = {
    "/tf": "foxglove.FrameTransforms",
    "pose": "foxglove.PoseInFrame",
    "scan": "foxglove.LaserScan",
    "forecast": "foxglove.Grid",
    "uncertainty": "foxglove.Grid",
    "observed": "foxglove.Grid",
    "scores": "coopuq.ForecastScores",
}


def _config(tmp, tiny, ckpt, *extra):
    return compose(
        [
            "job=forecast",
            "scale=smoke",
            "fusion=early",
            "threads=1",
            f"out_dir={tmp}",
            f"forecast.input={tiny}",
            f"forecast.checkpoint={ckpt}",
            *extra,
        ]
    )


def _checkpoint(path, **predictor):
    """An untrained early-fusion predictor of the smoke widths, saved as a checkpoint."""
    cfg = compose(["scale=smoke", "out_dir=unused"]).predictor
    cfg = dataclasses.replace(cfg, **predictor)
    torch.manual_seed(0)
    return save_predictor(CooperativePredictor(cfg, "early"), path, trained_as="early"), cfg


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    tiny = shared_tiny(tmp_path_factory)
    tmp = tmp_path_factory.mktemp("forecast")
    ckpt, _ = _checkpoint(tmp / "model.pt")
    metrics = run_job(_config(tmp / "run", tiny, ckpt))
    return tiny, tmp, ckpt, metrics


def _read(path):
    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            by_topic[channel.topic].append((schema.name, message.log_time, decoded))
    return by_topic


def _decode(grid) -> np.ndarray:
    """(h, S, S) from a Grid of h float32 fields, read with the Grid's own strides."""
    rows = len(grid.data) // grid.row_stride
    raw = np.frombuffer(grid.data, dtype="<f4").reshape(rows, grid.column_count, -1)
    return np.stack([raw[:, :, f.offset // 4] for f in grid.fields])


def test_the_mcap_holds_every_channel_in_order_with_the_conventions_geometry(made):
    tiny, tmp, _, metrics = made
    msgs = _read(metrics["out"])
    episode, _ = find_episode(tiny, 0, "test")
    active, t_len = episode.active, episode.num_steps
    for topic, rows in msgs.items():
        kind = topic if topic == "/tf" else topic.rsplit("/", 1)[1]
        if kind in SCHEMAS:
            assert {r[0] for r in rows} == {SCHEMAS[kind]}, topic
        times = [r[1] for r in rows]
        assert times == sorted(times) and len(set(times)) == len(times), topic
    stamps = np.rint(episode.timestamps * 1e9).astype(np.int64)
    for i in range(episode.num_robots):
        # a forecast wherever the robot was active over its last 5 steps, an observed future
        # where it is also active over the next 5
        past = [t for t in range(4, t_len) if active[t - 4 : t + 1, i].all()]
        full = [t for t in past if t + H < t_len and active[t + 1 : t + H + 1, i].all()]
        got = [lt for _, lt, _ in msgs[f"/robot_{i}/forecast"]]
        assert got == [int(stamps[t]) for t in past]
        assert [lt for _, lt, _ in msgs[f"/robot_{i}/observed"]] == [int(stamps[t]) for t in full]
        assert len(msgs[f"/robot_{i}/scores"]) == len(full)
        for _, _, grid in msgs[f"/robot_{i}/forecast"] + msgs[f"/robot_{i}/uncertainty"]:
            assert grid.frame_id == f"robot_{i}"
            # grid[r, c] covers ego x in [(c-32) 0.1, (c-31) 0.1): the corner at (-3.2, -3.2)
            assert (grid.pose.position.x, grid.pose.position.y) == (-3.2, -3.2)
            q = grid.pose.orientation
            assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
            assert grid.column_count == S and grid.cell_size.x == grid.cell_size.y == 0.1
            assert grid.cell_stride == 4 * H and grid.row_stride == 4 * H * S
            assert [f.name for f in grid.fields] == FIELDS
            assert len(grid.data) == S * S * H * 4
    assert metrics["windows"] == sum(len(msgs[f"/robot_{i}/forecast"]) for i in range(3))


def test_the_forecasts_are_the_predictors_output_for_the_same_windows(made):
    tiny, tmp, ckpt, metrics = made
    cfg = _config(tmp / "unused", tiny, ckpt)
    msgs = _read(metrics["out"])
    model = CooperativePredictor(cfg.predictor, "early", "uncertainty")
    state = torch.load(ckpt, weights_only=True)
    model.load_state_dict(state)
    model.eval()
    window = WindowConfig(fusion="early", neighbor_windows=True, past=5, future=5)
    ds = WindowDataset(tiny, "test", window)
    by_step = defaultdict(list)
    for k, (_, _, robot, t) in enumerate(ds.items.tolist()):
        by_step[t].append((robot, k))
    checked = 0
    for t, rows in sorted(by_step.items()):
        if len(rows) != 3:
            continue  # the job's batch at t holds every ready robot; compare full steps
        items = [ds[k] for _, k in sorted(rows)]
        batch = {key: torch.stack([it[key] for it in items]) for key in items[0]}
        batch.pop("future")
        torch.manual_seed(step_seed(cfg.seed, t))
        with torch.inference_mode():
            out = model(batch, samples=cfg.eval.samples)
        for row, (robot, _) in enumerate(sorted(rows)):
            stamp = int(round(t * 0.1 * 1e9))
            grids = {
                q: next(g for _, lt, g in msgs[f"/robot_{robot}/{q}"] if lt == stamp)
                for q in ("forecast", "uncertainty", "observed")
            }
            np.testing.assert_array_equal(_decode(grids["forecast"]), out["pred"][row].numpy())
            unc = out["uncertainty"][row].numpy()
            np.testing.assert_array_equal(_decode(grids["uncertainty"]), unc)
            np.testing.assert_array_equal(_decode(grids["observed"]), items[row]["future"].numpy())
            checked += 1
    assert checked >= 3


def test_scores_are_ssim_and_iou_of_the_written_grids(made):
    from coopuq.metrics.forecast import per_map_global_ssim, per_map_iou_authors

    msgs = _read(made[3]["out"])
    forecasts = {lt: g for _, lt, g in msgs["/robot_0/forecast"]}
    observed = {lt: g for _, lt, g in msgs["/robot_0/observed"]}
    for _, lt, scores in msgs["/robot_0/scores"]:
        pred, seen = _decode(forecasts[lt]), _decode(observed[lt])
        np.testing.assert_allclose(scores.ssim, per_map_global_ssim(pred, seen).numpy(), 1e-6)
        p, g = pred > 0.5, seen > 0.5
        iou = (p & g).sum(axis=(1, 2)) / ((p | g).sum(axis=(1, 2)) + 1e-6)  # the authors' IoU
        np.testing.assert_allclose(scores.iou, iou, atol=1e-6)
        np.testing.assert_allclose(scores.iou, per_map_iou_authors(pred, seen).numpy(), 1e-6)


def test_same_config_and_seed_same_bytes(made):
    tiny, tmp, ckpt, metrics = made
    again = run_job(_config(tmp / "again", tiny, ckpt))
    assert open(again["out"], "rb").read() == open(metrics["out"], "rb").read()


def test_a_recording_without_scans_is_refused_before_anything_is_written(made):
    tiny, tmp, ckpt, _ = made
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    rec = tmp / "noscan.mcap"
    with rec.open("wb") as f:
        w = Writer(f)
        w.write_message("/tf", FrameTransforms(), log_time=0, publish_time=0)
        w.finish()
    cfg = _config(tmp / "noscan", rec, ckpt)
    with pytest.raises(ValueError, match="no LaserScan topic"):
        run_job(cfg)
    assert not (tmp / "noscan").exists()


def test_a_predictor_of_another_grid_size_is_refused_naming_the_difference(made, tmp_path):
    tiny, _, _, _ = made
    small, _ = _checkpoint(tmp_path / "small.pt", size=32)
    with pytest.raises(ValueError, match=r"predictor\.size: checkpoint 32, config 64"):
        run_job(_config(tmp_path / "run", tiny, small))
    assert not (tmp_path / "run").exists()


def test_an_unwritable_out_is_refused_before_the_predictor_is_loaded(made, tmp_path):
    tiny, _, ckpt, _ = made
    (tmp_path / "file").write_text("not a directory")
    for out, needle in (
        (tmp_path / "file" / "f.mcap", "is not a directory"),
        (tmp_path, "must name a .mcap file"),
    ):
        with pytest.raises(ValueError, match=needle):
            run_job(_config(tmp_path / "run", tiny, ckpt, f"forecast.out={out}"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_the_shipped_layout_opens_channels_and_fields_the_mcap_has(made):
    import json

    from tests.conftest import PROJECT_ROOT

    layout = json.loads((PROJECT_ROOT / "docs/foxglove/forecast_layout.json").read_text())
    msgs = _read(made[3]["out"])
    panels = layout["configById"]
    assert {"3D", "Plot"} == {key.split("!")[0] for key in panels}
    for key, panel in panels.items():
        for topic, settings in panel.get("topics", {}).items():
            assert topic in msgs, (key, topic)
            if "colorField" in settings:
                assert settings["colorField"] in FIELDS
        for path in panel.get("paths", []):
            topic, _, field = path["value"].partition(".")
            name, index = field.rstrip("]").split("[")
            assert topic in msgs and name in ("ssim", "iou") and int(index) < H

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)


@pytest.mark.skipif(
    not REAL_FIXTURES.is_dir(), reason=f"real fixtures not found at {REAL_FIXTURES}"
)
def test_a_two_robot_recording_gets_both_robots_forecasts(made, tmp_path):
    from tests.team_recordings import two_robots_one_mcap

    _, _, ckpt, _ = made
    rec = two_robots_one_mcap(tmp_path / "team.mcap", 30, 10**9)
    cfg = _config(tmp_path / "run", rec, ckpt, "forecast.frame=map")
    metrics = run_job(cfg)
    msgs = _read(metrics["out"])
    for robot in (0, 1):
        # the robot is active where it has a scan; a forecast wherever its last 5 steps are
        scans = np.array([lt for _, lt, _ in msgs[f"/robot_{robot}/scan"]])
        steps = np.rint(scans / 1e8).astype(int)
        on = np.zeros(steps.max() + H + 2, bool)
        on[steps] = True
        past = [t for t in range(4, len(on)) if on[t - 4 : t + 1].all()]
        got = [int(round(lt / 1e8)) for _, lt, _ in msgs[f"/robot_{robot}/forecast"]]
        assert got == past and len(past) > 10
        observed = [t for t in past if on[t + 1 : t + H + 1].all()]
        assert [int(round(lt / 1e8)) for _, lt, _ in msgs[f"/robot_{robot}/observed"]] == observed
    assert "tf map" in metrics["source"]
