"""viewer=foxglove: a WebSocket client on the loopback address watches job=episodes and
job=navigate; a taken port, a missing extra and a job with no episodes are one-line refusals.

The server tests need the `foxglove` extra (foxglove-sdk) and the `websockets` client (dev);
each skips saying which is missing. The refusals of a missing extra and of the wrong job run
everywhere."""

from __future__ import annotations

import importlib.util
import json
import socket
import struct
import sys
import threading
import time

import pytest

from coopuq.jobs.config import compose
from coopuq.jobs.registry import run_job

PROTOCOL = "foxglove.sdk.v1"  # the subprotocol foxglove-sdk's server speaks
MESSAGE_DATA = 0x01  # binary opcode: subscription id u32, log time u64 ns, payload

needs_sdk = pytest.mark.skipif(
    importlib.util.find_spec("foxglove") is None,
    reason="the foxglove extra is not installed (pip install 'coopuq[foxglove]': foxglove-sdk)",
)
needs_client = pytest.mark.skipif(
    importlib.util.find_spec("websockets") is None,
    reason="the websockets client (the dev extra) is not installed",
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _config(tmp_path, port: int, *extra: str, job: str = "episodes"):
    return compose(
        [
            f"job={job}",
            "scale=smoke",
            "viewer=foxglove",
            "episodes.count=1",
            "episodes.render.enabled=false",
            "scenario.max_steps=30",
            f"live.port={port}",
            "live.pace=fast",
            f"out_dir={tmp_path / 'run'}",
            *extra,
        ]
    )


def _connect(url: str, deadline: float):
    from websockets.sync.client import connect

    while True:
        try:
            return connect(url, subprotocols=[PROTOCOL], open_timeout=2)
        except OSError:  # the job has not started its server yet
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def _watch(port: int) -> tuple[dict, dict, dict]:
    """Connect, subscribe to every advertised channel, read until each has sent a message or
    the server closes: (channels by id, messages per topic, first payload per topic)."""
    channels, got, payloads = {}, {}, {}
    with _connect(f"ws://127.0.0.1:{port}", time.monotonic() + 60) as ws:
        assert ws.subprotocol == PROTOCOL
        while not channels:
            msg = json.loads(ws.recv(timeout=20))
            if msg["op"] == "advertise":
                channels = {c["id"]: c for c in msg["channels"]}
        subs = [{"id": k, "channelId": cid} for k, cid in enumerate(channels)]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        sub_to_topic = {s["id"]: channels[s["channelId"]]["topic"] for s in subs}
        try:
            while len(got) < len(channels):
                frame = ws.recv(timeout=60)
                if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                    sub, _stamp = struct.unpack_from("<IQ", frame, 1)
                    topic = sub_to_topic[sub]
                    got[topic] = got.get(topic, 0) + 1
                    payloads.setdefault(topic, frame[13:])
        except Exception as err:  # the server closing early ends the loop; checked by callers
            print(f"connection ended: {err!r}", file=sys.stderr)
    return channels, got, payloads


def _run_watched(cfg) -> tuple[dict, dict, dict, dict]:
    result: dict = {}
    job = threading.Thread(target=lambda: result.update(run_job(cfg)), daemon=True)
    job.start()
    channels, got, payloads = _watch(cfg.live.port)
    job.join(timeout=600)  # minutes only on a machine shared with other jobs
    assert not job.is_alive()
    return result, channels, got, payloads


def _nothing_listens(port: int) -> bool:
    """The server has stopped: a connection to its port is refused (a bind could still fail
    while the closed connections wait out TIME_WAIT)."""
    try:
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    except ConnectionRefusedError:
        return True
    return False


@needs_client
@needs_sdk
def test_a_client_on_loopback_gets_every_channel_and_the_server_stops(tmp_path, capsys):
    from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    port = _free_port()
    cfg = _config(tmp_path, port, "live.wait_s=30")
    result, channels, got, payloads = _run_watched(cfg)
    assert result["job"] == "episodes" and (tmp_path / "run" / "metrics.json").is_file()
    topics = {c["topic"] for c in channels.values()}
    robots = cfg.scenario.num_robots
    assert topics == {"/tf", "/scene", "/actions"} | {
        f"/robot_{i}/{q}" for i in range(robots) for q in ("pose", "scan")
    }
    schemas = {c["topic"]: c["schemaName"] for c in channels.values()}
    assert schemas["/robot_0/scan"] == "foxglove.LaserScan"
    assert schemas["/tf"] == "foxglove.FrameTransforms"
    assert set(got) == topics  # at least one message on every channel
    scan = LaserScan.FromString(payloads["/robot_0/scan"])
    assert len(scan.ranges) == cfg.scenario.num_beams and scan.frame_id == "robot_0"
    scene = SceneUpdate.FromString(payloads["/scene"])
    assert len(scene.entities) > 0
    assert _nothing_listens(port)  # the server stopped with the episode
    assert f"serving on ws://127.0.0.1:{port}" in capsys.readouterr().out


@needs_client
@needs_sdk
def test_navigate_of_a_trained_policy_streams_its_episode(tmp_path):
    policy = ["policy=perception", "fusion=none", f"cache_dir={tmp_path / 'cache'}"]
    run_job(compose(["job=policy", "scale=smoke", "rl.eval_episodes=0", *policy,
                     f"out_dir={tmp_path / 'train'}"]))  # fmt: skip
    port = _free_port()
    cfg = _config(
        tmp_path,
        port,
        *policy,
        "navigate.scenarios=[test]",
        "navigate.episodes=1",
        "navigate.max_steps=12",
        "navigate.record=false",
        "live.wait_s=30",
        job="navigate",
    )
    result, channels, got, payloads = _run_watched(cfg)
    assert result["job"] == "navigate" and result["scenarios"]["test"]["episodes"] == 1
    assert not result["trained_now"]  # the cached policy, not a new one
    assert set(got) == {c["topic"] for c in channels.values()}
    assert "/actions" in got and "/robot_0/scan" in got
    assert _nothing_listens(port)


@needs_client
@needs_sdk
def test_navigate_of_a_baseline_streams_its_episodes(tmp_path):
    port = _free_port()
    cfg = _config(
        tmp_path,
        port,
        "policy=navmesh",
        "navigate.scenarios=[test]",
        "navigate.episodes=1",
        "navigate.max_steps=20",
        "navigate.record=false",
        "live.wait_s=30",
        job="navigate",
    )
    result, channels, got, _ = _run_watched(cfg)
    assert result["job"] == "navigate" and result["scenarios"]["test"]["episodes"] == 1
    assert set(got) == {c["topic"] for c in channels.values()}
    assert _nothing_listens(port)


@needs_client
@needs_sdk
def test_live_forecasts_are_h_field_grids_in_the_robot_frame(tmp_path):
    import numpy as np
    import torch
    from foxglove_schemas_protobuf.Grid_pb2 import Grid

    from coopuq.models.checkpoint import save_predictor
    from coopuq.models.cooperative import CooperativePredictor

    predictor = compose(["scale=smoke", "out_dir=unused"]).predictor
    torch.manual_seed(0)
    ckpt = save_predictor(
        CooperativePredictor(predictor, "early"),
        tmp_path / "model.pt",
        trained_as="early",
    )
    port = _free_port()
    cfg = _config(
        tmp_path,
        port,
        "fusion=early",
        f"forecast.checkpoint={ckpt}",
        "live.forecast=true",
        "live.wait_s=30",
        "scenario.max_steps=10",  # τ = 5: forecasts from step 4 on
        "eval.samples=1",
    )
    _, channels, got, payloads = _run_watched(cfg)
    schemas = {c["topic"]: c["schemaName"] for c in channels.values()}
    h, size = cfg.dataset.future, 64
    for i in range(cfg.scenario.num_robots):
        for q in ("forecast", "uncertainty"):
            topic = f"/robot_{i}/{q}"
            assert schemas[topic] == "foxglove.Grid" and got[topic] >= 1
            grid = Grid.FromString(payloads[topic])
            assert [f.name for f in grid.fields] == [f"t+{k}" for k in range(1, h + 1)]
            assert grid.column_count == size and grid.frame_id == f"robot_{i}"
            assert abs(grid.cell_size.x - 0.1) < 1e-9
            assert abs(grid.pose.position.x + size * 0.05) < 1e-9  # centred on the robot
            cells = np.frombuffer(grid.data, np.float32)
            assert cells.size == size * size * h
            # probabilities and entropy / ln 2 (eq. 9): float32 rounding reaches 1 + 1e-6 at p = 1/2
            assert ((cells >= 0) & (cells <= 1 + 1e-5)).all()


@needs_sdk
def test_a_taken_port_is_one_line_naming_it(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ValueError, match=rf"^live.port={port}: 127.0.0.1:{port} is taken"):
            run_job(_config(tmp_path, port))
    assert not (tmp_path / "run").exists()  # refused before anything is written


def test_the_missing_extra_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove raises ImportError
    needs = r"^viewer=foxglove needs .*pip install 'coopuq\[foxglove\]'"
    with pytest.raises(ValueError, match=needs):
        run_job(_config(tmp_path, _free_port()))
    assert not (tmp_path / "run").exists()


def test_a_viewer_needs_a_job_that_runs_episodes(tmp_path):
    with pytest.raises(ValueError, match=r"viewer=foxglove: only job=episodes\|navigate"):
        _config(tmp_path, 0, job="predict")
