"""A recording's TF tree: edges sampled over time, chained and composed into planar poses.

Pure geometry on transform samples already read from a recording (`recordings.read_tf_poses`
does the reading); failures are ValueErrors without a file name, which the reader adds.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

__all__ = ["TfEdge", "chain_poses", "edges_from_samples", "find_chain"]

Edge = tuple[str, str]  # (parent frame, child frame)


@dataclass
class TfEdge:
    """Transform samples of one TF edge: the child frame's pose in the parent frame (3-D)."""

    stamps: np.ndarray  # (N,) float64 seconds, increasing
    trans: np.ndarray  # (N, 3)
    rot: Rotation  # N rotations

    def at(self, t: np.ndarray) -> tuple[np.ndarray, Rotation]:
        """Interpolated at times t (Q,), holding the ends → ((Q, 3), Q rotations)."""
        if self.stamps.size == 1:
            quat = np.repeat(self.rot.as_quat(), t.size, axis=0)
            return np.repeat(self.trans, t.size, axis=0), Rotation.from_quat(quat)
        tc = np.clip(t, self.stamps[0], self.stamps[-1])
        trans = np.stack([np.interp(tc, self.stamps, c) for c in self.trans.T], axis=-1)
        return trans, Slerp(self.stamps, self.rot)(tc)


def edges_from_samples(samples: dict[Edge, list], static: set[Edge]) -> dict[Edge, TfEdge]:
    """Edges from rows (stamp, x, y, z, qx, qy, qz, qw) per (parent, child).

    A static edge keeps its last sample; of equal stamps the last sample wins. A non-finite
    or zero-quaternion sample is a ValueError naming the edge.
    """
    edges = {}
    for key, rows in samples.items():
        arr = np.asarray(rows, dtype=np.float64)
        arr = arr[np.argsort(arr[:, 0], kind="stable")]
        if key in static:
            arr = arr[-1:]
        arr = arr[np.append(arr[1:, 0] != arr[:-1, 0], True)]
        if not (np.isfinite(arr).all() and (np.linalg.norm(arr[:, 4:], axis=1) > 0).all()):
            raise ValueError(f"TF {key[0]!r} -> {key[1]!r} has a non-finite or zero transform")
        edges[key] = TfEdge(arr[:, 0], arr[:, 1:4], Rotation.from_quat(arr[:, 4:]))
    return edges


def find_chain(
    edges: dict[Edge, TfEdge], parent: str, child: str
) -> list[tuple[Edge, bool]] | None:
    """Edges from parent to child as [(edge, forward)], by breadth-first search, or None."""
    links: dict[str, list] = {}
    for a, b in edges:
        links.setdefault(a, []).append((b, (a, b), True))
        links.setdefault(b, []).append((a, (a, b), False))
    back: dict[str, tuple | None] = {parent: None}
    todo = deque([parent])
    while todo:
        frame = todo.popleft()
        for nxt, edge, forward in links.get(frame, []):
            if nxt not in back:
                back[nxt] = (frame, edge, forward)
                todo.append(nxt)
    if child not in back:
        return None
    path, frame = [], child
    while back[frame] is not None:
        frame, edge, forward = back[frame]
        path.append((edge, forward))
    return path[::-1]


def chain_poses(
    edges: dict[Edge, TfEdge], static: set[Edge], chain: list[tuple[Edge, bool]]
) -> tuple[np.ndarray, np.ndarray]:
    """Planar pose of the chain's end in its start frame: (stamps (T,), poses (T, 3) x, y, yaw).

    The chain is composed in 3-D and projected to the plane at the end. The stamps are those
    of the chain's most frequently published dynamic edge; other dynamic edges are
    interpolated there (held at their ends); a chain of static edges gives one sample.
    """
    dynamic = [edges[e] for e, _ in chain if e not in static]
    times = (
        max(dynamic, key=lambda e: e.stamps.size).stamps if dynamic else edges[chain[0][0]].stamps
    )
    trans, rot = np.zeros((times.size, 3)), Rotation.identity(times.size)
    for edge, forward in chain:
        t_e, r_e = edges[edge].at(times)
        if not forward:
            r_e = r_e.inv()
            t_e = -r_e.apply(t_e)
        trans, rot = trans + rot.apply(t_e), rot * r_e
    x_axis = rot.apply(np.array([1.0, 0.0, 0.0]))
    return times.copy(), np.column_stack([trans[:, :2], np.arctan2(x_axis[:, 1], x_axis[:, 0])])
