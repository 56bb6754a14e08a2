"""The social metrics of the authors' later version: ITR and SD (as in CrowdNav++).

A robot intrudes when its clearance to the nearest pedestrian (centre distance minus both
radii, so 0 is touching: coopuq.geometry.nearest_disk_clearance, recorded per step by the
world) is below the personal-space margin. ITR is the fraction of the robot's steps with an
intrusion; SD the mean clearance over those steps. The margin is a parameter of the navigation
job (`navigate.personal_space`, default 0.5 m of clearance: with our 0.3 m pedestrians, 0.8 m
around the pedestrian's centre, inside the 0.45-1.2 m personal zone of proxemics studies).
"""

from __future__ import annotations

import numpy as np

PERSONAL_SPACE = 0.5  # m of clearance


def intrusion_time_ratio(clearance: np.ndarray, personal_space: float = PERSONAL_SPACE) -> float:
    """ITR of one robot: the fraction of its T steps with clearance < personal_space.

    clearance (T,) m, one value per step the robot was in the world; 0.0 when T = 0.
    """
    if len(clearance) == 0:
        return 0.0
    return float(np.mean(np.asarray(clearance) < personal_space))


def social_distance(clearance: np.ndarray, personal_space: float = PERSONAL_SPACE) -> float:
    """SD of one robot: the mean clearance (m) over its steps with an intrusion; NaN if none.

    clearance (T,) m.
    """
    c = np.asarray(clearance)
    inside = c[c < personal_space]
    return float(inside.mean()) if inside.size else float("nan")
