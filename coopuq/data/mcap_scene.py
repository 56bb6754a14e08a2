"""The `/scene` channel of an exported episode: arena, obstacles, goals, robots and pedestrians
as Foxglove SceneEntities, one SceneUpdate per step."""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from coopuq.data.schema import EpisodeData, WorldTrack
from coopuq.sim.render import (
    HEADING_COLOR,
    LEG_COLOR,
    OBSTACLE_FILL,
    OBSTACLE_OUTLINE,
    WALL_COLOR,
    robot_color,
)

WORLD_FRAME = "world"
WALL_HEIGHT = 0.5
OBSTACLE_HEIGHT = 1.0
ROBOT_HEIGHT = 0.3
BODY_HEIGHT = 1.7
LEG_HEIGHT = 0.8
GOAL_RADIUS = 0.15
LINE_THICKNESS = 0.03
BODY_COLOR = (60, 170, 90)  # the renderer's pedestrian green, drawn at BODY_ALPHA
BODY_ALPHA = 0.35


def offset_pose(x: float, y: float, z: float = 0.0) -> Pose:
    """A translation without rotation."""
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(w=1.0))


class SceneStream:
    """Builds each step's SceneUpdate and deletes the entities that have disappeared.

    Every update carries the static entities too: on a seek Foxglove clears the scene and
    replays only the latest message of each topic, so static things sent once at t0 would
    vanish as soon as the user scrubs. They compress to almost nothing in the chunk.
    """

    def __init__(self, ep: EpisodeData) -> None:
        self._ep = ep
        self._static = _static_entities(ep.world, ep.goals)
        self._previous: set[str] = set()

    def update(self, t: int, stamp: Timestamp, ep: EpisodeData | None = None) -> SceneUpdate:
        """The scene at step t of `ep` (default: the stream's episode; a live stream passes each
        step as a one-step episode of the same world): static entities, active robots, present
        pedestrians, and deletions of what has disappeared since the last update."""
        ep = self._ep if ep is None else ep
        entities = self._static + _robot_entities(ep, t)
        if ep.world is not None:
            entities += _pedestrian_entities(ep.world, t)
        update = SceneUpdate()
        ids = {e.id for e in entities}
        for gone in sorted(self._previous - ids):
            update.deletions.add(timestamp=stamp, type=SceneEntityDeletion.MATCHING_ID, id=gone)
        for entity in entities:
            added = update.entities.add()
            added.CopyFrom(entity)
            added.timestamp.CopyFrom(stamp)
        self._previous = ids
        return update


def _rgba(rgb: tuple[int, int, int], alpha: float = 1.0) -> Color:
    """A Foxglove Color from 8-bit RGB."""
    return Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=alpha)


def _entity(entity_id: str, **primitives: list) -> SceneEntity:
    """A world-frame entity that lives until replaced or deleted."""
    return SceneEntity(frame_id=WORLD_FRAME, id=entity_id, **primitives)


def _outline(polygon: np.ndarray, z: float, rgb: tuple[int, int, int]) -> LinePrimitive:
    """A closed outline of the (K, 2) polygon at height z."""
    return LinePrimitive(
        type=LinePrimitive.LINE_LOOP,
        pose=offset_pose(0.0, 0.0),
        thickness=LINE_THICKNESS,
        points=[Point3(x=float(x), y=float(y), z=z) for x, y in polygon],
        color=_rgba(rgb),
    )


def _prism(polygon: np.ndarray, height: float, color: Color, top: bool) -> TriangleListPrimitive:
    """The sides of the (K, 2) convex polygon extruded to `height`, and its top as a fan."""
    k = len(polygon)
    points = [Point3(x=float(x), y=float(y), z=z) for z in (0.0, height) for x, y in polygon]
    indices: list[int] = []
    for a in range(k):
        b = (a + 1) % k
        indices += [a, b, k + b, a, k + b, k + a]
    if top:
        for a in range(1, k - 1):
            indices += [k, k + a, k + a + 1]
    return TriangleListPrimitive(
        pose=offset_pose(0.0, 0.0), points=points, color=color, indices=indices
    )


def _cylinder(x: float, y: float, radius: float, height: float, color: Color) -> CylinderPrimitive:
    """An upright cylinder standing on the floor at (x, y)."""
    return CylinderPrimitive(
        pose=offset_pose(x, y, 0.5 * height),
        size=Vector3(x=2.0 * radius, y=2.0 * radius, z=height),
        bottom_scale=1.0,
        top_scale=1.0,
        color=color,
    )


def _static_entities(world: WorldTrack | None, goals: np.ndarray | None) -> list[SceneEntity]:
    """Arena walls, obstacles (extruded polygons) and goals (flat disks in the robot's colour)."""
    entities = []
    if world is not None:
        w, h = float(world.width), float(world.height)
        arena = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
        walls = _prism(arena, WALL_HEIGHT, _rgba(WALL_COLOR, 0.4), top=False)
        outline = _outline(arena, 0.0, WALL_COLOR)
        entities.append(_entity("arena", lines=[outline], triangles=[walls]))
        for k, polygon in enumerate(world.obstacles):
            poly = np.asarray(polygon, dtype=np.float64)
            fill = _prism(poly, OBSTACLE_HEIGHT, _rgba(OBSTACLE_FILL), top=True)
            outline = _outline(poly, OBSTACLE_HEIGHT, OBSTACLE_OUTLINE)
            entities.append(_entity(f"obstacle_{k}", lines=[outline], triangles=[fill]))
    if goals is not None:
        for i, (x, y) in enumerate(np.asarray(goals, dtype=np.float64)):
            disk = _cylinder(float(x), float(y), GOAL_RADIUS, 0.02, _rgba(robot_color(i), 0.6))
            entities.append(_entity(f"goal_{i}", cylinders=[disk]))
    return entities


def _robot_entities(ep: EpisodeData, t: int) -> list[SceneEntity]:
    """The robots active at step t: a cylinder in the robot's colour and a heading line."""
    entities = []
    r = float(ep.robot_radius)
    for i in np.flatnonzero(ep.active[t]):
        x, y, theta = (float(v) for v in ep.poses[t, i])
        body = _cylinder(x, y, r, ROBOT_HEIGHT, _rgba(robot_color(int(i))))
        z = ROBOT_HEIGHT + 0.01
        tip = Point3(x=x + r * float(np.cos(theta)), y=y + r * float(np.sin(theta)), z=z)
        heading = LinePrimitive(
            type=LinePrimitive.LINE_STRIP,
            pose=offset_pose(0.0, 0.0),
            thickness=LINE_THICKNESS,
            points=[Point3(x=x, y=y, z=z), tip],
            color=_rgba(HEADING_COLOR),
        )
        entities.append(_entity(f"robot_{i}", cylinders=[body], lines=[heading]))
    return entities


def _pedestrian_entities(world: WorldTrack, t: int) -> list[SceneEntity]:
    """Pedestrians at step t: a translucent body of their radius and two opaque legs."""
    entities = []
    body_color, leg_color = _rgba(BODY_COLOR, BODY_ALPHA), _rgba(LEG_COLOR)
    for j in range(world.human_position.shape[1]):
        position, legs = world.human_position[t, j], world.human_legs[t, j]
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(legs))):
            continue  # not in the world at this step
        x, y = (float(v) for v in position)
        cylinders = [_cylinder(x, y, float(world.human_radius[j]), BODY_HEIGHT, body_color)]
        cylinders += [
            _cylinder(float(lx), float(ly), float(lr), LEG_HEIGHT, leg_color) for lx, ly, lr in legs
        ]
        entities.append(_entity(f"pedestrian_{j}", cylinders=cylinders))
    return entities
