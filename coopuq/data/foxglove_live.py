"""A running episode streamed to the Foxglove app over its WebSocket protocol (foxglove-sdk).

`LiveView` starts a Foxglove WebSocket server (the optional `foxglove` extra: the
`foxglove-sdk` package) on 127.0.0.1 by default and sends, each step, the messages an export
writes for that step (`/tf`, `/scene`, `/robot_<i>/pose`, `/robot_<i>/scan`; the same
protobuf schemas, built from a one-step episode of the world), the robots' commanded
velocities as arrows (`/actions`, a SceneUpdate), and whatever else the caller adds (forecast
grids). Every channel is advertised when the view starts, so a client sees them all at once;
`wait_for_client` holds the episode until one subscribes. Log times are the wall clock. The
view has its own SDK context, so nothing else logged in the process reaches its clients.

A missing extra and a taken port are one-line ValueErrors; `close` stops the server.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LaserScan_pb2 import LaserScan
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap_protobuf.schema import build_file_descriptor_set

from coopuq.data.export_mcap import EpisodeMessages, timestamp
from coopuq.data.mcap_scene import WORLD_FRAME, SceneStream, offset_pose
from coopuq.data.schema import BeamLayout, EpisodeData, WorldTrack
from coopuq.geometry import rotate_vectors
from coopuq.sim.lidar import beam_angles

__all__ = ["LiveView", "env_step_episode", "require_sdk"]

EXTRA = "pip install 'coopuq[foxglove]' (the foxglove-sdk package)"
ARROW_COLOR = Color(r=1.0, g=0.55, b=0.0, a=1.0)


def require_sdk():
    """The foxglove-sdk module, or a one-line ValueError saying how to install it."""
    try:
        import foxglove
    except ImportError:
        raise ValueError(f"viewer=foxglove needs the foxglove extra: {EXTRA}") from None
    return foxglove


def env_step_episode(env) -> tuple[EpisodeData, BeamLayout]:
    """The environment's current step as a one-step episode (and its beam layout)."""
    w, scene, c = env.world, env.scene, env.config
    n = c.num_robots
    world = WorldTrack(
        scene.width,
        scene.height,
        [np.asarray(o, np.float64) for o in scene.obstacles],
        np.asarray(w.crowd.position, np.float32).reshape(1, -1, 2),
        np.asarray(w.crowd.radius, np.float32),
        np.asarray(w.legs, np.float32)[None],
    )
    ep = EpisodeData(
        scans=np.asarray(w.scans, np.float32)[None],
        poses=np.asarray(w.robot_pose, np.float64)[None],
        velocities=np.asarray(w.robot_vel, np.float32)[None],
        active=np.asarray(w.active, bool)[None],
        timestamps=np.zeros(1),
        robot_radius=c.robot.radius,
        goals=np.asarray(scene.robot_goals, np.float64),
        events=[None] * n,
        world=world,
    )
    return ep, BeamLayout(beam_angles(c.num_beams), c.max_range)


def _listener(foxglove, subscribed: threading.Event):
    """A ServerListener (the SDK's protocol, its other callbacks do nothing) that sets
    `subscribed` when a client first subscribes to a channel."""

    class Subscriptions(foxglove.ServerListener):
        def on_subscribe(self, client, channel) -> None:
            subscribed.set()

    return Subscriptions()


def _bind_error(host: str, port: int, err: Exception) -> ValueError:
    """The SDK's failure to listen as one line naming the option."""
    if "in use" in str(err).lower():
        return ValueError(
            f"live.port={port}: {host}:{port} is taken (another Foxglove server?); choose "
            "another port, or live.port=0 for a free one"
        )
    return ValueError(f"live.host={host!r}: cannot listen on {host}:{port} ({err})")


class LiveView:
    """A Foxglove WebSocket server for one job's episodes (see the module docstring)."""

    def __init__(
        self,
        num_robots: int,
        host: str = "127.0.0.1",
        port: int = 8765,
        extra_topics: dict | None = None,
    ) -> None:
        foxglove = require_sdk()
        self._foxglove, self._context = foxglove, foxglove.Context()
        self.subscribed = threading.Event()
        # every channel exists before the server listens, so a client's first advertisement
        # holds them all (one added later reaches a connected client in a second message)
        self.channels: dict = {}
        topics = {"/tf": FrameTransforms, "/scene": SceneUpdate, "/actions": SceneUpdate}
        for i in range(num_robots):
            topics |= {f"/robot_{i}/pose": PoseInFrame, f"/robot_{i}/scan": LaserScan}
        self.add_channels(topics | dict(extra_topics or {}))
        try:
            self.server = foxglove.start_server(
                name="coopuq",
                host=host,
                port=port,
                server_listener=_listener(foxglove, self.subscribed),
                context=self._context,
            )
        except (RuntimeError, OSError, ValueError) as err:
            raise _bind_error(host, port, err) from None
        self.host, self.port = host, self.server.port
        self.scene: SceneStream | None = None
        self._arrows: set[str] = set()

    def add_channels(self, topics: dict) -> None:
        """Advertise {topic: protobuf message class} (the forecasts, once their model is up)."""
        for topic, message_class in topics.items():
            self.channels[topic] = self._channel(topic, message_class)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _channel(self, topic: str, message_class):
        name = message_class.DESCRIPTOR.full_name
        data = build_file_descriptor_set(message_class).SerializeToString()
        schema = self._foxglove.Schema(name=name, encoding="protobuf", data=data)
        return self._foxglove.Channel(
            topic, schema=schema, message_encoding="protobuf", context=self._context
        )

    def wait_for_client(self, seconds: float) -> bool:
        """Wait up to `seconds` for a client to subscribe to a channel; whether one did."""
        return self.subscribed.wait(seconds) if seconds > 0 else self.subscribed.is_set()

    def new_episode(self, env) -> None:
        """A new episode's world: its static entities replace the last one's."""
        self.scene = SceneStream(env_step_episode(env)[0])

    def publish(
        self, env, actions: np.ndarray, extra: list[tuple[str, object]] = (), ns: int | None = None
    ) -> int:
        """Send the environment's current step, the robots' commands (N, 2) in their frames,
        and `extra` (topic, message) pairs, logged at `ns` (default: now); returns it."""
        ns = time.time_ns() if ns is None else ns
        ep, layout = env_step_episode(env)
        messages = EpisodeMessages(ep, layout, start_ns=ns, scene=self.scene).at(0)
        messages.append(("/actions", self._actions(ep, actions, timestamp(ns))))
        for topic, message in [*messages, *extra]:
            self.channels[topic].log(message.SerializeToString(), log_time=ns)
        return ns

    def _actions(self, ep: EpisodeData, actions: np.ndarray, stamp) -> SceneUpdate:
        """An arrow per active robot along its commanded velocity (world frame, 1 m per m/s)."""
        update = SceneUpdate()
        shown = set()
        for i in np.flatnonzero(ep.active[0]):
            x, y, theta = (float(v) for v in ep.poses[0, i])
            vx, vy = rotate_vectors(np.asarray(actions[i], np.float64), theta)
            speed = float(np.hypot(vx, vy))
            if speed < 1e-6:
                continue
            entity = SceneEntity(frame_id=WORLD_FRAME, id=f"action_{i}", timestamp=stamp)
            pose = offset_pose(x, y, 0.35)
            pose.orientation.z, pose.orientation.w = (
                float(np.sin(np.arctan2(vy, vx) / 2)),
                float(np.cos(np.arctan2(vy, vx) / 2)),
            )
            entity.arrows.add(
                pose=pose,
                shaft_length=max(speed - 0.1, 0.02),
                shaft_diameter=0.04,
                head_length=0.1,
                head_diameter=0.1,
                color=ARROW_COLOR,
            )
            update.entities.append(entity)
            shown.add(entity.id)
        for gone in sorted(self._arrows - shown):
            update.deletions.add(timestamp=stamp, type=SceneEntityDeletion.MATCHING_ID, id=gone)
        self._arrows = shown
        return update

    def close(self) -> None:
        for channel in self.channels.values():
            channel.close()
        self.server.stop()
