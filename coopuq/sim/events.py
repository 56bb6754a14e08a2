"""A robot's terminal events, and which one wins when several happen in one step.

A robot is done at its goal (closer than `EnvConfig.goal_radius`) or at its first collision;
`timeout` marks a robot still running when the episode is truncated. When a collision and the
goal coincide in one step the collision wins (safety first), and between collisions the most
severe one: human, then robot, then obstacle (`COLLISIONS` is in that order).
"""

from __future__ import annotations

GOAL = "goal"
COLLISION_OBSTACLE = "collision_obstacle"
COLLISION_HUMAN = "collision_human"
COLLISION_ROBOT = "collision_robot"
TIMEOUT = "timeout"
EVENTS = (GOAL, COLLISION_OBSTACLE, COLLISION_HUMAN, COLLISION_ROBOT, TIMEOUT)
COLLISIONS = (COLLISION_HUMAN, COLLISION_ROBOT, COLLISION_OBSTACLE)  # most severe first
