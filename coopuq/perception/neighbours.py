"""Who hears whom: the one rule that picks each robot's neighbours.

Used by the simulator's `neighbors` observation (`coopuq.sim.env`), by the prediction windows
of recorded episodes (`coopuq.data.windows`) and by the live ones (`coopuq.perception.online`),
so a policy, a dataset and a live predictor agree on who robot i talks to:

    the other robots j != i, active, with |p_j − p_i| <= comm_radius, nearest first, at most K;
    equal distances keep the lower robot index first.

Distances are Euclidean between world positions, computed as hypot(p_j − p_i) (the same bits
from either robot's side). Numpy and numba only: the simulator may import this module. One
world's robots (positions (N, 2), the simulator's every step) take a numba loop with the same
comparisons and order as the batched numpy path (tests/test_sim_kernels.py checks they agree).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["nearest_neighbours", "neighbours_of"]


def nearest_neighbours(
    positions: np.ndarray, active: np.ndarray, comm_radius: float, max_neighbors: int
) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's neighbours under the rule above, batched over any leading dims.

    positions (..., N, 2) world x, y; active (..., N) bool. Returns (order, mask):
    order (..., N, K) int64, order[..., i, s] the robot in robot i's neighbour slot s, nearest
    first; mask (..., N, K) bool, False for padding slots (fewer than K robots qualify), whose
    order entries are other robots' indices and mean nothing.
    """
    p = np.asarray(positions, dtype=np.float64)
    alive = np.asarray(active, dtype=bool)
    if p.ndim < 2 or p.shape[-1] != 2 or alive.shape != p.shape[:-1]:
        raise ValueError(
            f"positions (..., N, 2) and active (..., N) disagree: {p.shape} vs {alive.shape}"
        )
    n, k = p.shape[-2], int(max_neighbors)
    if k < 0:
        raise ValueError(f"max_neighbors must be >= 0, got {max_neighbors!r}")
    if p.ndim == 2:
        return _one_world(p, alive, float(comm_radius), k)
    # [..., i, j] = |p_j − p_i|, the unheard (self, inactive, too far) at infinity
    dist = np.hypot(
        p[..., None, :, 0] - p[..., :, None, 0], p[..., None, :, 1] - p[..., :, None, 1]
    )
    dist[~(alive[..., None, :] & (dist <= comm_radius))] = np.inf
    dist.reshape(*dist.shape[:-2], n * n)[..., :: n + 1] = np.inf
    # a stable sort puts the heard first, nearest first, ties in robot order
    order = np.argsort(dist, axis=-1, kind="stable")[..., :k]
    heard = (dist < np.inf).sum(axis=-1)
    if order.shape[-1] < k:  # fewer robots than slots
        order = np.concatenate([order, np.zeros((*order.shape[:-1], k - n), np.int64)], -1)
    mask = np.arange(k) < heard[..., None]
    return order, mask


@numba.njit(cache=True)
def _one_world(
    p: np.ndarray, alive: np.ndarray, comm_radius: float, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """`nearest_neighbours` of positions (N, 2), alive (N,): the same distances, the same
    stable order (the heard nearest first, then the unheard in robot order), the same padding."""
    n = p.shape[0]
    order = np.zeros((n, k), dtype=np.int64)
    mask = np.zeros((n, k), dtype=np.bool_)
    dist = np.empty(n)
    rank = np.empty(n, dtype=np.int64)
    for i in range(n):
        heard = 0
        for j in range(n):
            d = math.hypot(p[j, 0] - p[i, 0], p[j, 1] - p[i, 1])
            dist[j] = d if (j != i and alive[j] and d <= comm_radius) else math.inf
            heard += dist[j] < math.inf
            # insertion keeps equal distances in robot order, as a stable sort does
            m = j
            while m > 0 and dist[rank[m - 1]] > dist[j]:
                rank[m] = rank[m - 1]
                m -= 1
            rank[m] = j
        for s in range(min(k, n)):
            order[i, s] = rank[s]
            mask[i, s] = s < heard
    return order, mask


def neighbours_of(
    positions: np.ndarray, active: np.ndarray, robot: int, comm_radius: float, max_neighbors: int
) -> list[int]:
    """Robot `robot`'s neighbours (nearest first, at most K) among positions (N, 2), active (N,)."""
    order, mask = nearest_neighbours(positions, active, comm_radius, max_neighbors)
    return [int(j) for j in order[robot][mask[robot]]]
