"""The physical world: pymunk bodies and contacts, robots and pedestrians stepped together.

Pedestrians are dynamic pymunk bodies whose velocity ORCA sets each step; their contacts with
walls, obstacles and each other are resolved physically, so they never walk through obstacles.
Robots are dynamic bodies whose contacts are detected but not resolved (`process_collision =
False`): a robot's motion is exactly its controller's, pedestrians are never pushed by robots
(robots are invisible to them), and the first contact ends the robot's episode. A robot that is
done (goal or collision) leaves the world.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numba
import numpy as np
import pymunk
import pymunk.batch as batch

from coopuq.geometry import nearest_disk_clearance
from coopuq.sim.events import COLLISION_HUMAN, COLLISION_OBSTACLE, COLLISION_ROBOT, COLLISIONS, GOAL
from coopuq.sim.lidar import beam_angles, polygon_segments, rectangle_segments, scan
from coopuq.sim.navigation import NavGraph
from coopuq.sim.pedestrians import Crowd
from coopuq.sim.robots import track_commands, turn_active
from coopuq.sim.scenarios import EnvConfig
from coopuq.sim.scene import Scene

STATIC, ROBOT, HUMAN = 1, 2, 3
HUMAN_MASS = 70.0
ROBOT_MASS = 20.0
_STILL = np.zeros((1, 2))


def check_pedestrians_can_walk(scene: Scene, graph_for: Callable[[float], NavGraph]) -> None:
    """Every pedestrian needs room to walk, and a scripted one a route through its goals.

    Otherwise the episode would stop with an error later: when a pedestrian draws a random goal
    from a free space too small to sample (a corridor barely wider than the pedestrian: the
    planner inflates obstacles by the radius rounded up to 5 cm), or turns to a goal it cannot
    reach. Goals are projected into free space as the crowd does.
    """
    probe = np.random.default_rng(0)  # not the episode's generator: checking changes no episode
    roomy: set[int] = set()
    for i, p in enumerate(scene.pedestrians):
        graph = graph_for(float(p.radius))
        if id(graph) not in roomy:
            try:
                graph.sample_free(probe, 1)
            except RuntimeError:
                raise ValueError(
                    f"pedestrian {i} at ({p.start[0]:.2f}, {p.start[1]:.2f}) has no room to walk: "
                    f"free space for its radius {p.radius:g} m (planned with {graph.clearance:g} m "
                    "from obstacles and walls) is empty or too small"
                ) from None
            roomy.add(id(graph))
        if p.goals is None:
            continue
        here, where = p.start, "its start"
        for k, goal in enumerate(p.goals):
            target = goal if graph.is_free(goal[None])[0] else graph.nearest_free(goal)
            if not np.isfinite(graph.path_length(here, target)):
                raise ValueError(
                    f"pedestrian {i} goal {k} at ({goal[0]:.2f}, {goal[1]:.2f}) cannot be "
                    f"reached from {where} by a pedestrian of radius {p.radius:g} m"
                )
            here, where = target, f"goal {k}"


class World:
    """One episode's physical state. `step` advances it by dt."""

    def __init__(
        self,
        scene: Scene,
        cfg: EnvConfig,
        rng: np.random.Generator,
        graph_for: Callable[[float], NavGraph],
    ):
        check_pedestrians_can_walk(scene, graph_for)
        self.scene, self.cfg = scene, cfg
        self.time, self.steps = 0.0, 0
        # data collection keeps robots in the world after their events (contacts are never
        # resolved for robots, so this changes nothing for anyone else)
        self.persistent = False
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self._add_statics(scene)
        n = scene.num_robots
        self.robot_pose = scene.robot_starts.astype(np.float64).copy()
        self.robot_vel = np.zeros((n, 2))
        self.robot_goal = scene.robot_goals.astype(np.float64).copy()
        self.active = np.ones(n, dtype=bool)
        self.events: list[str | None] = [None] * n
        self._contacts: list[set[str]] = [set() for _ in range(n)]
        self._robot_bodies = [
            self._add_disk(p[:2], cfg.robot.radius, ROBOT_MASS, ROBOT, i)
            for i, p in enumerate(self.robot_pose)
        ]
        self.crowd = Crowd(
            scene.pedestrians,
            scene.obstacles,
            scene.width,
            scene.height,
            cfg.goal_interval,
            rng,
            graph_for,
            cfg.dt,
            goal_rule=cfg.pedestrian_goal_rule,
            goal_range=cfg.pedestrian_goal_range,
        )
        self._human_bodies = [
            self._add_disk(p, r, HUMAN_MASS, HUMAN, i)
            for i, (p, r) in enumerate(zip(self.crowd.position, self.crowd.radius, strict=True))
        ]
        self._install_handlers()
        # one buffer each way for the whole episode: a fresh pymunk.batch.Buffer per step leaks
        # its native arrays (pymunk 7.4; its docs recommend reuse)
        self._read_buf, self._write_buf = batch.Buffer(), batch.Buffer()
        self._index_records()
        self.legs = self.crowd.legs() if len(self.crowd) else np.zeros((0, 2, 3))
        self.segments = (
            np.concatenate(
                [rectangle_segments(scene.width, scene.height), polygon_segments(scene.obstacles)]
            )
            if scene.obstacles
            else rectangle_segments(scene.width, scene.height)
        )
        self.beam_angles = beam_angles(cfg.num_beams)
        self.scans = self.scan()

    # -- construction -----------------------------------------------------------------------
    def _add_statics(self, scene: Scene) -> None:
        w, h = scene.width, scene.height
        corners = [(0, 0), (w, 0), (w, h), (0, h)]
        shapes = [
            pymunk.Segment(self.space.static_body, corners[k], corners[(k + 1) % 4], 0.01)
            for k in range(4)
        ]
        shapes += [
            pymunk.Poly(self.space.static_body, [tuple(v) for v in o]) for o in scene.obstacles
        ]
        for s in shapes:
            s.collision_type = STATIC
            s.friction = 0.0
        self.space.add(*shapes)

    def _add_disk(self, xy, radius: float, mass: float, kind: int, index: int) -> pymunk.Body:
        body = pymunk.Body(mass, float("inf"))
        body.position = (float(xy[0]), float(xy[1]))
        shape = pymunk.Circle(body, float(radius))
        shape.collision_type, shape.friction = kind, 0.0
        shape.index = index  # which robot / pedestrian this shape is
        self.space.add(body, shape)
        return body

    def _index_records(self) -> None:
        """Map pymunk's native body order to robot and pedestrian indices (for batch I/O)."""
        buf = self._read_buf
        buf.clear()
        batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
        robot = {b.id: i for i, b in enumerate(self._robot_bodies)}
        human = {b.id: i for i, b in enumerate(self._human_bodies)}
        self._robot_rec = np.array([k for k, b in enumerate(ids) if b in robot], dtype=np.int64)
        self._robot_idx = np.array([robot[b] for b in ids if b in robot], dtype=np.int64)
        self._human_rec = np.array([k for k, b in enumerate(ids) if b in human], dtype=np.int64)
        self._human_idx = np.array([human[b] for b in ids if b in human], dtype=np.int64)
        self._records = len(ids)
        # record k of the space takes row _gather[k] of [robot_vel; human_vel; 0] (any other
        # body stands still); the crowd's pedestrian j is record _human_order[j]
        gather = np.full(len(ids), len(self._robot_bodies) + len(self._human_bodies))
        gather[self._robot_rec] = self._robot_idx
        gather[self._human_rec] = len(self._robot_bodies) + self._human_idx
        self._gather = gather
        self._human_order = self._human_rec[np.argsort(self._human_idx)]

    def _install_handlers(self) -> None:
        def touch(kind_of_other: str) -> Callable:
            def begin(arbiter: pymunk.Arbiter, space, data) -> None:
                arbiter.process_collision = False
                a, b = arbiter.shapes
                for shape, other in ((a, b), (b, a)):
                    if shape.collision_type == ROBOT:
                        kind = COLLISION_ROBOT if other.collision_type == ROBOT else kind_of_other
                        self._contacts[shape.index].add(kind)

            return begin

        self.space.on_collision(ROBOT, STATIC, begin=touch(COLLISION_OBSTACLE))
        if self.cfg.pedestrian_collision == "body":
            self.space.on_collision(ROBOT, HUMAN, begin=touch(COLLISION_HUMAN))
        else:  # "legs": robots pass through the body disk; `_leg_contacts` tests the legs

            def ignore(arbiter: pymunk.Arbiter, space, data) -> None:
                arbiter.process_collision = False

            self.space.on_collision(ROBOT, HUMAN, begin=ignore)
        self.space.on_collision(ROBOT, ROBOT, begin=touch(COLLISION_ROBOT))

    # -- stepping ---------------------------------------------------------------------------
    def distances_to_goal(self) -> np.ndarray:
        d = self.robot_goal - self.robot_pose[:, :2]
        return np.hypot(d[:, 0], d[:, 1])

    def pedestrian_clearance(self) -> np.ndarray:
        """(N,) each robot's clearance (m) to its nearest pedestrian, body to body (+inf with
        no pedestrians): what the social metrics ITR and SD read (coopuq.metrics.social)."""
        return nearest_disk_clearance(
            self.robot_pose[:, :2], self.cfg.robot.radius, self.crowd.position, self.crowd.radius
        )

    def step(self, actions: np.ndarray) -> list[str | None]:
        """Advance by dt with robot-frame actions (N, 2) (rows of inactive robots are ignored).

        Returns the events of this step per robot: a terminal event, or None.
        """
        robot, dt = self.cfg.robot, self.cfg.dt
        self.robot_vel = track_commands(
            np.asarray(actions, dtype=np.float64),
            self.robot_pose[:, 2],
            self.robot_vel,
            self.active,
            robot.max_speed,
            robot.max_accel * dt,
        )
        human_vel = self.crowd.plan(self.time)
        # pymunk's body order: the robots' and pedestrians' rows of [robot_vel; human_vel]
        velocities = np.concatenate([self.robot_vel, human_vel, _STILL])[self._gather]
        buf = self._write_buf
        buf.clear()
        buf.set_float_buf(velocities.tobytes())
        batch.set_space_bodies(self.space, batch.BodyFields.VELOCITY, buf)
        self.space.step(dt)
        self.time = round(self.time + dt, 10)
        self.steps += 1
        self._read_back(dt)
        return self._classify()

    def _read_back(self, dt: float) -> None:
        buf = self._read_buf
        buf.clear()
        batch.get_space_bodies(
            self.space, batch.BodyFields.POSITION | batch.BodyFields.VELOCITY, buf
        )
        rec = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
        self.robot_pose[self._robot_idx, :2] = rec[self._robot_rec, :2]
        robot = self.cfg.robot
        turn_active(
            self.robot_pose[:, 2],
            self.robot_vel,
            self.active,
            robot.max_yaw_rate * dt,
            robot.turn_min_speed,
        )
        if len(self.crowd):
            humans = rec[self._human_order]
            self.crowd.sync(humans[:, :2], humans[:, 2:])
            self.legs = self.crowd.legs()

    def _leg_contacts(self) -> None:
        """Robots touching a leg circle (the "legs" collision shape of pedestrians)."""
        if not len(self.crowd):
            return
        touching = _touching_legs(
            self.robot_pose, self.active, self.legs.reshape(-1, 3), self.cfg.robot.radius
        )
        for i in np.flatnonzero(touching):
            self._contacts[i].add(COLLISION_HUMAN)

    def _classify(self) -> list[str | None]:
        """Terminal events of this step; done robots leave the world after the scan."""
        if self.cfg.pedestrian_collision == "legs":
            self._leg_contacts()
        events: list[str | None] = [None] * len(self.active)
        at_goal = self.distances_to_goal() < self.cfg.goal_radius
        for i in np.flatnonzero(self.active):
            hit = [kind for kind in COLLISIONS if kind in self._contacts[i]]
            if hit:
                events[i] = hit[0]
            elif at_goal[i]:
                events[i] = GOAL
            self._contacts[i].clear()
        self.scans = self.scan()
        for i, e in enumerate(events):
            if e is not None and not self.persistent:
                self.events[i] = e
                self.active[i] = False
                self.robot_vel[i] = 0.0
                body = self._robot_bodies[i]
                self.space.remove(body, *body.shapes)
        if any(e is not None for e in events):
            self._index_records()
        return events

    # -- sensing and snapshots --------------------------------------------------------------
    def circles(self) -> np.ndarray:
        """(C, 3) what the LiDAR sees besides walls and obstacles: legs and active robots."""
        legs = self.legs.reshape(-1, 3)
        idx = np.flatnonzero(self.active)
        out = np.empty((len(legs) + len(idx), 3))
        out[: len(legs)] = legs
        out[len(legs) :, :2] = self.robot_pose[idx, :2]
        out[len(legs) :, 2] = self.cfg.robot.radius
        return out

    def scan(self) -> np.ndarray:
        """(N, B) float32 ranges of every robot (its own disk contains the origin: unseen).

        Read-only: observations hand out views of it.
        """
        ranges = scan(
            self.robot_pose, self.beam_angles, self.segments, self.circles(), self.cfg.max_range
        )
        ranges.flags.writeable = False
        return ranges

    def state(self, names: list[str]) -> dict:
        """The plain snapshot described in docs/world_state.md."""
        crowd = self.crowd
        return {
            "time": self.time,
            "step": self.steps,
            "arena": {"width": self.scene.width, "height": self.scene.height},
            "obstacles": [o.copy() for o in self.scene.obstacles],
            "robots": {
                "names": list(names),
                "pose": self.robot_pose.copy(),
                "velocity": self.robot_vel.copy(),
                "radius": np.full(len(self.active), self.cfg.robot.radius),
                "goal": self.robot_goal.copy(),
                "active": self.active.copy(),
                "event": list(self.events),
            },
            "humans": {
                "position": crowd.position.copy(),
                "velocity": crowd.velocity.copy(),
                "radius": crowd.radius.copy(),
                "legs": self.legs.copy(),
                "goal": crowd.goal.copy(),
            },
            "lidar": {
                "angles": self.beam_angles.copy(),
                "ranges": self.scans.copy(),
                "max_range": self.cfg.max_range,
            },
        }


@numba.njit(cache=True)
def _touching_legs(
    poses: np.ndarray, active: np.ndarray, legs: np.ndarray, radius: float
) -> np.ndarray:
    """(N,) bool: active robot i (poses (N, 3)) is closer than `radius` to a leg circle's
    boundary, hypot(leg - robot) - leg radius < radius for some row of legs (L, 3)."""
    out = np.zeros(poses.shape[0], dtype=np.bool_)
    for i in range(poses.shape[0]):
        if active[i]:
            for k in range(legs.shape[0]):
                gap = math.hypot(legs[k, 0] - poses[i, 0], legs[k, 1] - poses[i, 1]) - legs[k, 2]
                if gap < radius:
                    out[i] = True
                    break
    return out
