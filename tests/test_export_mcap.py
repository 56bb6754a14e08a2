"""Exporting an episode to MCAP and reading it back with the mcap reader."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from coopuq.data.export_mcap import export_episode_mcap
from coopuq.data.schema import BeamLayout, EpisodeData, WorldTrack

T, N, B, M, S = 5, 2, 16, 2, 64
MAX_RANGE = 7.0
SQUARE = np.array([[2.0, 2.0], [3.0, 2.0], [3.0, 3.0], [2.0, 3.0]])


def _layout() -> BeamLayout:
    return BeamLayout(angles=-np.pi + np.arange(B) * 2 * np.pi / B, max_range=MAX_RANGE)


def _world() -> WorldTrack:
    steps = np.arange(T, dtype=np.float32)[:, None]
    position = np.stack(
        [np.column_stack([1.0 + 0.1 * steps[:, 0], np.full(T, 4.0)]), np.full((T, 2), 4.5)],
        axis=1,
    ).astype(np.float32)
    legs = np.zeros((T, M, 2, 3), dtype=np.float32)
    legs[..., 0, :2] = position + np.float32([0.0, 0.1])
    legs[..., 1, :2] = position - np.float32([0.0, 0.1])
    legs[..., 2] = 0.07
    return WorldTrack(
        width=6.0,
        height=5.0,
        obstacles=[SQUARE.copy()],
        human_position=position,
        human_radius=np.array([0.3, 0.35], dtype=np.float32),
        human_legs=legs,
    )


def _episode(real: bool = False) -> EpisodeData:
    rng = np.random.default_rng(0)
    scans = rng.uniform(0.5, MAX_RANGE, size=(T, N, B)).astype(np.float32)
    scans[:, :, ::5] = MAX_RANGE  # beams without a return
    t = np.arange(T)
    poses = np.zeros((T, N, 3))
    poses[:, 0] = np.column_stack([1.0 + 0.2 * t, np.full(T, 1.0), 0.3 * t])
    poses[:, 1] = np.column_stack([5.0 - 0.1 * t, 3.5 + 0.05 * t, np.pi - 0.4 * t])
    active = np.ones((T, N), dtype=bool)
    active[4, 1] = False  # robot 1 leaves after step 3
    return EpisodeData(
        scans=scans,
        poses=poses,
        velocities=np.zeros((T, N, 2), dtype=np.float32),
        active=active,
        timestamps=0.1 * t,
        goals=None if real else np.array([[5.0, 1.0], [1.0, 4.0]]),
        events=[None, "goal"],
        world=None if real else _world(),
        meta={"source": "test", "seed": 3},
    )


def _ground_truth(robot: int, t: int) -> np.ndarray:
    return np.random.default_rng(100 * robot + t).random((S, S), dtype=np.float32)


def _read(path: Path) -> dict[str, list]:
    """topic → [(log_time, publish_time, schema name, decoded message)] in log-time order."""
    out: dict[str, list] = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out[channel.topic].append(
                (message.log_time, message.publish_time, schema.name, decoded)
            )
    return dict(out)


def _header_stamps(msg) -> list:
    """The timestamps inside a decoded message (per transform, per scene entity, or its own)."""
    if hasattr(msg, "transforms"):
        return [tf.timestamp for tf in msg.transforms]
    if hasattr(msg, "entities"):
        return [e.timestamp for e in [*msg.entities, *msg.deletions]]
    return [msg.timestamp]


def _yaw(q) -> float:
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y**2 + q.z**2)))


def _angle_diff(a: float, b: float) -> float:
    return float(abs((a - b + np.pi) % (2 * np.pi) - np.pi))


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[Path, dict[str, list]]:
    path = tmp_path_factory.mktemp("mcap") / "episode.mcap"
    result = export_episode_mcap(_episode(), _layout(), path, ground_truth=_ground_truth)
    assert result == path
    return path, _read(path)


def test_channels_and_schemas(exported):
    _, topics = exported
    expected = {"/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate"}
    for i in range(N):
        expected[f"/robot_{i}/scan"] = "foxglove.LaserScan"
        expected[f"/robot_{i}/pose"] = "foxglove.PoseInFrame"
        expected[f"/robot_{i}/ground_truth"] = "foxglove.Grid"
    assert {topic: msgs[0][2] for topic, msgs in topics.items()} == expected


def test_message_counts(exported):
    _, topics = exported
    counts = {topic: len(msgs) for topic, msgs in topics.items()}
    assert counts["/tf"] == counts["/scene"] == T
    for kind in ("scan", "pose", "ground_truth"):
        assert counts[f"/robot_0/{kind}"] == T
        assert counts[f"/robot_1/{kind}"] == T - 1
    assert [len(m[3].transforms) for m in topics["/tf"]] == [2, 2, 2, 2, 1]


def test_log_times_are_step_times(exported):
    _, topics = exported
    for topic, msgs in topics.items():
        times = [m[0] for m in msgs]
        assert times == [m[1] for m in msgs]
        assert times == [t * 100_000_000 for t in range(len(msgs))], topic
        for log_time, _, _, decoded in msgs:
            assert {s.seconds * 10**9 + s.nanos for s in _header_stamps(decoded)} == {log_time}
    all_times = [m[0] for msgs in topics.values() for m in msgs]
    assert min(all_times) == 0 and max(all_times) == (T - 1) * 100_000_000


def test_scan_ranges_and_angles(exported):
    _, topics = exported
    ep, layout = _episode(), _layout()
    for i, count in ((0, T), (1, T - 1)):
        for t in range(count):
            scan = topics[f"/robot_{i}/scan"][t][3]
            assert scan.frame_id == f"robot_{i}"
            assert scan.start_angle == pytest.approx(layout.angles[0])
            assert scan.end_angle == pytest.approx(layout.angles[-1])
            expected = np.where(ep.scans[t, i] >= MAX_RANGE, np.inf, ep.scans[t, i])
            np.testing.assert_array_equal(np.array(scan.ranges, dtype=np.float32), expected)
    assert np.isinf(topics["/robot_0/scan"][0][3].ranges[0])


def test_tf_and_pose_match_the_poses(exported):
    _, topics = exported
    ep = _episode()
    for t, msg in enumerate(topics["/tf"]):
        for tf in msg[3].transforms:
            assert tf.parent_frame_id == "world"
            i = int(tf.child_frame_id.removeprefix("robot_"))
            x, y, theta = ep.poses[t, i]
            assert (tf.translation.x, tf.translation.y, tf.translation.z) == pytest.approx(
                (x, y, 0)
            )
            assert _angle_diff(_yaw(tf.rotation), theta) < 1e-9
    pose = topics["/robot_1/pose"][2][3]
    assert pose.frame_id == "world"
    assert (pose.pose.position.x, pose.pose.position.y) == pytest.approx(tuple(ep.poses[2, 1, :2]))
    assert _angle_diff(_yaw(pose.pose.orientation), ep.poses[2, 1, 2]) < 1e-9


def test_grid_decodes_to_the_input(exported):
    _, topics = exported
    msg = topics["/robot_1/ground_truth"][3][3]
    assert msg.frame_id == "robot_1"
    assert (msg.column_count, msg.cell_stride, msg.row_stride) == (S, 4, 4 * S)
    assert (msg.cell_size.x, msg.cell_size.y) == pytest.approx((0.1, 0.1))
    assert (msg.pose.position.x, msg.pose.position.y) == pytest.approx((-3.2, -3.2))
    assert [(f.name, f.offset) for f in msg.fields] == [("occupancy", 0)]
    grid = np.frombuffer(msg.data, dtype="<f4").reshape(-1, msg.column_count)
    np.testing.assert_array_equal(grid, _ground_truth(1, 3))


def test_scene_entities(exported):
    _, topics = exported
    first = {e.id: e for e in topics["/scene"][0][3].entities}
    assert set(first) == {
        "arena", "obstacle_0", "goal_0", "goal_1", "robot_0", "robot_1",
        "pedestrian_0", "pedestrian_1",
    }  # fmt: skip
    outline = first["obstacle_0"].lines[0]
    assert [(p.x, p.y) for p in outline.points] == [tuple(v) for v in SQUARE]
    fill = first["obstacle_0"].triangles[0]
    assert len(fill.indices) % 3 == 0 and max(fill.indices) < len(fill.points)
    arena = first["arena"].lines[0]
    assert {(p.x, p.y) for p in arena.points} == {(0, 0), (6, 0), (6, 5), (0, 5)}
    body, *legs = first["pedestrian_1"].cylinders
    assert body.size.x == pytest.approx(0.7) and len(legs) == 2
    assert first["robot_0"].cylinders[0].size.x == pytest.approx(0.4)
    last = topics["/scene"][-1][3]
    assert "robot_1" not in {e.id for e in last.entities}
    assert [d.id for d in last.deletions] == ["robot_1"]
    assert all(not m[3].deletions for m in topics["/scene"][:-1])


def test_summary_and_metadata(exported):
    path, topics = exported
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    counts = {
        summary.channels[c].topic: k for c, k in summary.statistics.channel_message_counts.items()
    }
    assert counts == {topic: len(msgs) for topic, msgs in topics.items()}
    info = metadata["coopuq.episode"]
    assert (info["num_robots"], info["num_beams"], info["no_return"]) == ("2", "16", "inf")
    assert json.loads(info["events"]) == [None, "goal"]
    assert json.loads(info["meta"]) == {"seed": 3, "source": "test"}


def test_same_input_same_bytes(exported, tmp_path):
    path, _ = exported
    again = export_episode_mcap(_episode(), _layout(), tmp_path / "b.mcap", _ground_truth)
    assert again.read_bytes() == path.read_bytes()


def test_real_recording_has_scans_and_tf_only(tmp_path):
    path = export_episode_mcap(_episode(real=True), _layout(), tmp_path / "real.mcap")
    topics = _read(path)
    assert set(topics) == {"/tf"} | {f"/robot_{i}/{k}" for i in range(N) for k in ("scan", "pose")}
    assert len(topics["/robot_1/scan"]) == T - 1


def test_error_leaves_no_file(tmp_path):
    def failing(robot: int, t: int) -> np.ndarray:
        if t == 2:
            raise RuntimeError("simulated failure")
        return _ground_truth(robot, t)

    with pytest.raises(RuntimeError, match="simulated failure"):
        export_episode_mcap(_episode(), _layout(), tmp_path / "ep.mcap", ground_truth=failing)
    assert list(tmp_path.iterdir()) == []


def test_error_keeps_an_existing_file(tmp_path):
    path = tmp_path / "ep.mcap"
    path.write_bytes(b"old")
    bad = BeamLayout(angles=np.sort(np.random.default_rng(1).uniform(-3, 3, B)), max_range=7.0)
    with pytest.raises(ValueError, match="evenly spaced"):
        export_episode_mcap(_episode(), bad, path)
    with pytest.raises(ValueError, match="scans must be"):
        export_episode_mcap(
            _episode(), BeamLayout(angles=np.linspace(-3, 3, B + 1), max_range=7), path
        )
    with pytest.raises(ValueError, match="square"):
        export_episode_mcap(_episode(), _layout(), path, lambda i, t: np.zeros((4, 5)))
    assert list(tmp_path.iterdir()) == [path] and path.read_bytes() == b"old"
