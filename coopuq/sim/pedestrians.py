"""Pedestrians: shortest paths around obstacles, goal changes, ORCA avoidance, walking legs.

Each pedestrian walks the shortest path on the visibility graph of the obstacles inflated by its
radius (the NavMesh stand-in), towards a goal that changes every `goal_interval` seconds (or
through a scripted goal sequence). Velocities come from ORCA (RVO2 through `pyrvo`) among the
pedestrians and the static obstacles; robots are invisible to them. For the LiDAR a pedestrian is
two leg circles that swing with a walking gait inside the body disk.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numba
import numpy as np
from pyrvo import RVOSimulator

from coopuq.sim.navigation import NavGraph
from coopuq.sim.scene import PedestrianSpec

WAYPOINT_TOLERANCE = 0.25  # m: a waypoint counts as reached within this distance
ARRIVAL_RADIUS = 0.3  # m: under the "arrival" goal rule, a goal this close counts as reached
GOAL_RULES = ("interval", "arrival")
ARRIVAL_TIME = 0.5  # s: pedestrians slow down to arrive at their goal in about this time
REPLAN_EVERY = 10  # steps between checks that the next waypoint is still in sight


@dataclass(frozen=True)
class GaitConfig:
    """Leg geometry, in units of the body radius, and the stride length."""

    stride: float = 0.7  # metres walked per full gait cycle
    lateral: float = 0.35  # sideways offset of each leg centre
    leg_radius: float = 0.22
    swing: float = 0.45  # forward/backward swing amplitude at walking speed >= 1 m/s


@dataclass(frozen=True)
class OrcaConfig:
    """RVO2 parameters shared by all pedestrians."""

    neighbor_dist: float = 3.0
    max_neighbors: int = 10
    time_horizon: float = 2.0
    time_horizon_obst: float = 0.5


def leg_circles(
    position: np.ndarray,
    heading: np.ndarray,
    radius: np.ndarray,
    phase: np.ndarray,
    speed: np.ndarray,
    gait: GaitConfig = GaitConfig(),
) -> np.ndarray:
    """Two leg circles per pedestrian → (M, 2, 3) as (x, y, r).

    position (M, 2), heading (M,), body radius (M,), gait phase (M,) in radians, speed (M,) m/s.
    The legs sit `lateral·r` left and right of the centre and swing in antiphase along the
    heading by `swing·r·min(1, speed)·sin(phase)`; both stay inside the body disk.
    """
    fwd = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    left = np.stack([-fwd[:, 1], fwd[:, 0]], axis=-1)
    swing = (gait.swing * radius * np.minimum(1.0, speed) * np.sin(phase))[:, None]
    side = (gait.lateral * radius)[:, None]
    legs = np.empty((len(position), 2, 3))
    legs[:, 0, :2] = position + side * left + swing * fwd
    legs[:, 1, :2] = position - side * left - swing * fwd
    legs[:, :, 2] = (gait.leg_radius * radius)[:, None]
    return legs


@numba.njit(cache=True)
def _leg_circles_into(
    out: np.ndarray,
    position: np.ndarray,
    heading: np.ndarray,
    radius: np.ndarray,
    phase: np.ndarray,
    velocity: np.ndarray,
    lateral: float,
    leg_radius: float,
    swing: float,
) -> None:
    """`leg_circles` as one loop (the crowd's per-step path, same operations and bits), with
    speed = hypot(velocity (M, 2)); out (M, 2, 3)."""
    for m in range(position.shape[0]):
        c, s = math.cos(heading[m]), math.sin(heading[m])
        speed = math.hypot(velocity[m, 0], velocity[m, 1])
        sw = swing * radius[m] * min(1.0, speed) * math.sin(phase[m])
        side = lateral * radius[m]
        px, py = position[m, 0], position[m, 1]
        out[m, 0, 0] = px + side * (-s) + sw * c
        out[m, 0, 1] = py + side * c + sw * s
        out[m, 1, 0] = px - side * (-s) - sw * c
        out[m, 1, 1] = py - side * c - sw * s
        out[m, 0, 2] = out[m, 1, 2] = leg_radius * radius[m]


@numba.njit(cache=True)
def _advance_gait(
    phase: np.ndarray,
    heading: np.ndarray,
    old: np.ndarray,
    position: np.ndarray,
    velocity: np.ndarray,
    stride: float,
) -> None:
    """In place: the gait phase advances by the distance walked from old to position (M, 2),
    2π per stride; the heading follows velocity (M, 2) while faster than 0.05 m/s."""
    two_pi = 2.0 * math.pi
    for m in range(phase.shape[0]):
        moved = math.hypot(position[m, 0] - old[m, 0], position[m, 1] - old[m, 1])
        phase[m] = (phase[m] + two_pi * moved / stride) % two_pi
        vx, vy = velocity[m, 0], velocity[m, 1]
        if math.hypot(vx, vy) > 0.05:
            heading[m] = math.atan2(vy, vx)


@numba.njit(cache=True)
def _preferred_velocities(
    target: np.ndarray,
    position: np.ndarray,
    final: np.ndarray,
    max_speed: np.ndarray,
    arrival_time: float,
) -> np.ndarray:
    """(M, 2) full speed towards target (M, 2), min(max speed, distance / arrival_time) on a
    final approach."""
    out = np.empty(position.shape)
    for m in range(position.shape[0]):
        dx, dy = target[m, 0] - position[m, 0], target[m, 1] - position[m, 1]
        dist = math.hypot(dx, dy)
        speed = min(max_speed[m], dist / arrival_time) if final[m] else max_speed[m]
        k = speed / max(dist, 1e-9)
        out[m, 0] = dx * k
        out[m, 1] = dy * k
    return out


def wall_obstacles(width: float, height: float, t: float = 1.0) -> list[np.ndarray]:
    """The arena border as four counter-clockwise slabs just outside [0, W] x [0, H]."""
    boxes = [
        (-t, -t, width + t, 0.0),
        (-t, height, width + t, height + t),
        (-t, 0.0, 0.0, height),
        (width, 0.0, width + t, height),
    ]
    return [np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)]) for x0, y0, x1, y1 in boxes]


class Crowd:
    """The pedestrians' intentions and velocities; positions are owned by the physics world."""

    def __init__(
        self,
        specs: Sequence[PedestrianSpec],
        obstacles: Sequence[np.ndarray],
        width: float,
        height: float,
        goal_interval: tuple[float, float],
        rng: np.random.Generator,
        graph_for: Callable[[float], NavGraph],
        dt: float,
        orca: OrcaConfig = OrcaConfig(),
        gait: GaitConfig = GaitConfig(),
        goal_rule: str = "interval",
        goal_range: float | None = None,
    ):
        """`goal_rule`: "interval" draws a new goal every `goal_interval` seconds (the paper,
        §V-A); "arrival" draws one when the goal is reached (the authors' Unity build).
        `goal_range`: new goals lie within this distance (m) of the pedestrian (None: anywhere).
        """
        if goal_rule not in GOAL_RULES:
            raise ValueError(f"pedestrian goal rule must be one of {GOAL_RULES}, got {goal_rule!r}")
        m = len(specs)
        self.dt, self.gait, self.rng, self.goal_interval = dt, gait, rng, goal_interval
        self.goal_rule, self.goal_range = goal_rule, goal_range
        self.position = np.array([s.start for s in specs], dtype=np.float64).reshape(m, 2)
        self.velocity = np.zeros((m, 2))
        self.radius = np.array([s.radius for s in specs], dtype=np.float64)
        self.max_speed = np.array([s.speed for s in specs], dtype=np.float64)
        self.heading = rng.uniform(-np.pi, np.pi, m)
        self.phase = rng.uniform(0.0, 2 * np.pi, m)
        self.scripted = [None if s.goals is None else np.asarray(s.goals) for s in specs]
        self.graphs = [graph_for(float(r)) for r in self.radius]
        self.goal = self.position.copy()
        self.paths: list[np.ndarray] = [np.zeros((0, 2)) for _ in range(m)]
        self.target = self.position.copy()  # the next waypoint of each pedestrian
        self._final = np.ones(m, dtype=bool)  # len(paths[i]) <= 1: on the final approach
        self._groups = [
            (g, np.flatnonzero([h is g for h in self.graphs]))
            for g in {id(g): g for g in self.graphs}.values()
        ]
        self.next_change = np.full(m, np.inf)
        self.goal_changes: list[list[float]] = [[] for _ in range(m)]  # times, for statistics
        self._script_index = np.zeros(m, dtype=int)
        self._steps = 0
        self._rvo = self._make_rvo(obstacles, width, height, orca)
        for i in range(m):
            if self.scripted[i] is not None and len(self.scripted[i]):
                self._set_goal(i, self.scripted[i][0], 0.0)
            elif self.scripted[i] is None:
                self._new_random_goal(i, 0.0)

    def _make_rvo(self, obstacles, width, height, orca: OrcaConfig) -> RVOSimulator:
        sim = RVOSimulator(
            self.dt,
            orca.neighbor_dist,
            orca.max_neighbors,
            orca.time_horizon,
            orca.time_horizon_obst,
            0.35,
            1.0,
        )
        for i, p in enumerate(self.position):
            sim.add_agent((float(p[0]), float(p[1])))
            sim.set_agent_radius(i, float(self.radius[i]))
            sim.set_agent_max_speed(i, float(self.max_speed[i]))
        for poly in [*obstacles, *wall_obstacles(width, height)]:
            sim.add_obstacle([(float(x), float(y)) for x, y in poly])
        sim.process_obstacles()
        return sim

    def __len__(self) -> int:
        return len(self.radius)

    def _set_goal(self, i: int, goal: np.ndarray, t: float) -> None:
        graph = self.graphs[i]
        goal = np.asarray(goal, dtype=np.float64)
        if not graph.is_free(goal[None])[0]:
            goal = graph.nearest_free(goal)
        self.goal[i] = goal
        self._set_path(i, graph.shortest_path(self.position[i], goal))
        self.goal_changes[i].append(t)

    def _set_path(self, i: int, path: np.ndarray) -> None:
        self.paths[i] = path
        self.target[i] = path[0] if len(path) else self.position[i]
        self._final[i] = len(path) <= 1

    def _new_random_goal(self, i: int, t: float) -> None:
        graph = self.graphs[i]
        if self.goal_rule == "interval":
            self.next_change[i] = t + self.rng.uniform(*self.goal_interval)
        for _ in range(50):  # a goal in a pocket cut off from the pedestrian is drawn again
            goal = self._draw_goal(graph, self.position[i])
            try:
                path = graph.shortest_path(self.position[i], goal)
            except ValueError:
                continue
            self.goal[i] = goal
            self._set_path(i, path)
            self.goal_changes[i].append(t)
            return

    def _draw_goal(self, graph: NavGraph, position: np.ndarray) -> np.ndarray:
        """A free point, uniform within `goal_range` of `position` when a range is set."""
        if self.goal_range is None:
            return graph.sample_free(self.rng, 1)[0]
        for _ in range(20):
            r = self.goal_range * np.sqrt(self.rng.uniform(size=16))
            a = self.rng.uniform(-np.pi, np.pi, 16)
            candidates = position + np.column_stack([r * np.cos(a), r * np.sin(a)])
            free = candidates[graph.is_free(candidates)]
            if len(free):
                return free[0]
        return graph.nearest_free(position)  # boxed in: stay put

    def _update_intentions(self, t: float) -> None:
        """Goal changes that are due, waypoint progress, and replanning when a path is blocked."""
        for i in np.flatnonzero(t >= self.next_change):
            self._new_random_goal(i, t)
        if self.goal_rule == "arrival":
            arrived = np.hypot(*(self.goal - self.position).T) < ARRIVAL_RADIUS
            for i in np.flatnonzero(arrived):
                if self.scripted[i] is None:
                    self._new_random_goal(i, t)
        final = self._final.copy()  # as it was before the waypoints below advance
        d = self.target - self.position
        dist = np.hypot(d[:, 0], d[:, 1])
        for i in np.flatnonzero(~final & (dist < WAYPOINT_TOLERANCE)):
            path = self.paths[i][1:]
            while len(path) > 1 and np.hypot(*(path[0] - self.position[i])) < WAYPOINT_TOLERANCE:
                path = path[1:]
            self._set_path(i, path)
        for i in np.flatnonzero(final & (dist < 0.1)):
            self._advance_script(i, t)
        if self._steps % REPLAN_EVERY == 0:
            for graph, idx in self._groups:
                blocked = idx[~graph.segments_clear(self.position[idx], self.target[idx])]
                for i in blocked:
                    self._set_path(i, graph.shortest_path(self.position[i], self.goal[i]))

    def _advance_script(self, i: int, t: float) -> None:
        goals = self.scripted[i]
        if goals is None or self._script_index[i] + 1 >= len(goals):
            return
        self._script_index[i] += 1
        self._set_goal(i, goals[self._script_index[i]], t)

    def preferred_velocities(self) -> np.ndarray:
        """(M, 2): full speed towards the next waypoint, slowing down on the final approach."""
        return _preferred_velocities(
            self.target, self.position, self._final, self.max_speed, ARRIVAL_TIME
        )

    def plan(self, t: float) -> np.ndarray:
        """Intentions at time t and ORCA velocities for the next step → (M, 2)."""
        self._update_intentions(t)
        self._steps += 1
        pref = self.preferred_velocities().tolist()
        position, velocity = self.position.tolist(), self.velocity.tolist()
        sim = self._rvo
        for i in range(len(self)):
            sim.set_agent_position(i, position[i])
            sim.set_agent_velocity(i, velocity[i])
            sim.set_agent_pref_velocity(i, pref[i])
        sim.do_step()
        return np.array(
            [sim.get_agent_velocity(i).to_tuple() for i in range(len(self))], dtype=np.float64
        ).reshape(len(self), 2)

    def sync(self, position: np.ndarray, velocity: np.ndarray) -> None:
        """Take the physics result of a step: advance gait phase and heading."""
        position = np.array(position, dtype=np.float64)
        velocity = np.array(velocity, dtype=np.float64)
        phase, heading = self.phase.copy(), self.heading.copy()
        _advance_gait(phase, heading, self.position, position, velocity, self.gait.stride)
        self.phase, self.heading = phase, heading
        self.position, self.velocity = position, velocity

    def legs(self) -> np.ndarray:
        """(M, 2, 3) leg circles at the current state."""
        g = self.gait
        out = np.empty((len(self), 2, 3))
        _leg_circles_into(
            out,
            self.position,
            self.heading,
            self.radius,
            self.phase,
            self.velocity,
            g.lateral,
            g.leg_radius,
            g.swing,
        )
        return out
