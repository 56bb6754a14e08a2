"""The predictor in the loop: every observed robot's fused forecast and uncertainty map.

Both functions return (pred, unc), each (B, h, S, S) in [0, 1], for B robots' windows, and
run under the caller's `torch.no_grad()`, drawing the samples from torch's global generator.

* no forecast sharing (fusion none, early with aggregate none, middle): the model's forward;
  its uncertainty is eq. 9 of the ego's M samples.
* forecast sharing (late, or early with aggregate max | uncertainty), two ways to get the
  neighbours' forecasts (`ObservationConfig.messages`):

  - `shared` (`SharedForecasts`): each robot forecasts once from its own window and sends
    that forecast; the ego fuses the ones its neighbours sent d steps ago, kept in a ring of
    the last d + 1 steps (what a team of robots does; B windows through the backbone).
  - `recompute` (`predict_fused`): as `CooperativePredictor.forward` in eval mode, the ego
    windows and each present neighbour's window, rebuilt by the ego's window at t − d, go
    through the backbone together (B + n windows, up to (1 + K)·B).

  Without pose noise the neighbour's window is the same in both (bit for bit, the padding of
  an episode's start included), so they differ only in who draws the neighbour's M samples.
  Fusion is `CooperativePredictor.fuse` (eq. 5 or eq. 10, the delay aligned in time). The
  uncertainty is eq. 11 with uncertainty fusion; with max fusion it is the ego's own eq. 9
  (the issue: "without uncertainty fusion the uncertainty map is the ego's own"), where the
  model's forward would return the entropy of the fused map.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from coopuq.fusion import entropy
from coopuq.models.cooperative import CooperativePredictor, scatter_rows
from coopuq.perception.neighbours import nearest_neighbours

__all__ = ["MESSAGES", "SharedForecasts", "predict_fused"]

MESSAGES = ("shared", "recompute")


def _fuse(model, ego_samples: Tensor, nbr_p: Tensor, nbr_u: Tensor | None, batch: dict):
    ego_u = entropy(ego_samples)
    if model.aggregate == "uncertainty":
        return model.fuse(ego_samples.mean(0), nbr_p, batch, ego_u, nbr_u)
    pred, _ = model.fuse(ego_samples.mean(0), nbr_p, batch)
    return pred, ego_u


def predict_fused(
    model: CooperativePredictor, batch: dict[str, Tensor], samples: int, backbone=None
) -> tuple[Tensor, Tensor]:
    """(pred, unc) of the windows in batch (past (B, τ, S, S); for forecast sharing also
    neighbor_past (B, K, τ, S, S), neighbor_pose, neighbor_mask (B, K), delay (B,)), the
    neighbours' forecasts recomputed from their windows (`recompute`). backbone: what runs
    `model.backbone` (e.g. a compiled copy; default the backbone itself)."""
    past = batch["past"]
    backbone = model.backbone if backbone is None else backbone
    if model.fusion == "middle":
        out = model(batch, samples=samples)
        return out["pred"], out["uncertainty"]
    if not model.shares_forecasts:  # CooperativePredictor.forward of these modes
        out = backbone(past, samples=samples)
        return out["pred"], entropy(out["samples"])
    b, k = batch["neighbor_mask"].shape
    flat = batch["neighbor_past"].reshape(b * k, *past.shape[1:])
    index = torch.nonzero(batch["neighbor_mask"].reshape(-1) > 0).squeeze(1)
    joint = backbone(torch.cat([past, flat[index]]), samples=samples)["samples"]
    nbr = joint[:, b:]  # (M, n, h, S, S)
    h, s = joint.shape[2], joint.shape[-1]
    nbr_p = scatter_rows(nbr.mean(0), index, b * k).reshape(b, k, h, s, s)
    nbr_u = None
    if model.aggregate == "uncertainty":
        nbr_u = scatter_rows(entropy(nbr), index, b * k).reshape(b, k, h, s, s)
    return _fuse(model, joint[:, :b], nbr_p, nbr_u, batch)


class SharedForecasts:
    """The forecasts the E × R robots sent over the last d + 1 steps, and the fusion of the
    ones each ego hears (`shared` messages, module docstring).

    Per step: `update(starts, step, poses, observed)` with the step's world poses (E, R, 3)
    and observed (E, R) mask; then `predict(model, rows, ready, samples)`. An env that starts
    an episode has every slot filled with its first step (the robots stood still), as its
    window buffer is.
    """

    def __init__(self, num_envs: int, num_robots: int, delay: int, comm_radius, max_neighbors):
        self.delay, self.length = int(delay), int(delay) + 1
        self.comm_radius, self.max_neighbors = comm_radius, int(max_neighbors)
        self.poses = np.zeros((self.length, num_envs, num_robots, 2))
        self.observed = np.zeros((self.length, num_envs, num_robots), bool)
        self.step = np.zeros(num_envs, np.int64)  # steps since each env's episode start
        self.pred: Tensor | None = None  # (length, E, R, h, S, S) forecasts sent
        self.unc: Tensor | None = None
        self._starts = np.zeros(num_envs, bool)

    def update(self, starts: np.ndarray, poses: np.ndarray, observed: np.ndarray) -> None:
        """Record the step's poses (E, R, 3) and observed (E, R); starts (E,) bool."""
        self.step = np.where(starts, 0, self.step + 1)
        slot = self.step % self.length
        envs = np.arange(len(slot))
        self.poses[:, starts], self.observed[:, starts] = poses[starts, :, :2], observed[starts]
        self.poses[slot, envs], self.observed[slot, envs] = poses[..., :2], observed
        self._starts = starts.copy()

    def heard(self) -> tuple[np.ndarray, np.ndarray]:
        """Who each robot hears now: the neighbours at t − d (the windows' rule), (E, R, K)
        robot indices and mask."""
        sent = (self.step - self.delay) % self.length
        envs = np.arange(len(sent))
        return nearest_neighbours(
            self.poses[sent, envs], self.observed[sent, envs], self.comm_radius, self.max_neighbors
        )

    def predict(
        self,
        model: CooperativePredictor,
        rows: dict[str, Tensor],
        ready: np.ndarray,
        neighbor_mask: np.ndarray,
        samples: int,
        backbone=None,
    ) -> tuple[Tensor, Tensor]:
        """(pred, unc) (B, h, S, S) of the ready robots (E, R) bool, whose windows are rows
        (past (B, τ, S, S), neighbor_pose, neighbor_mask (B, K), delay (B,)); neighbor_mask
        (E, R, K) the windows' own, as numpy. One backbone pass over the B egos; each robot's
        forecast is stored as sent, then every ego fuses what its neighbours sent d steps ago."""
        backbone = model.backbone if backbone is None else backbone
        out = backbone(rows["past"], samples=samples)["samples"]  # (M, B, h, S, S)
        e_n, r_n = ready.shape
        h, s, device = out.shape[2], out.shape[-1], out.device
        if self.pred is None:
            self.pred = out.new_zeros((self.length, e_n, r_n, h, s, s))
            self.unc = out.new_zeros((self.length, e_n, r_n, h, s, s))
        flat = torch.from_numpy(np.flatnonzero(ready)).to(device)
        slot = torch.from_numpy(self.step % self.length).to(device)
        envs = torch.arange(e_n, device=device)
        begun = torch.from_numpy(np.flatnonzero(self._starts)).to(device)
        for store, sent_now in ((self.pred, out.mean(0)), (self.unc, entropy(out))):
            now = out.new_zeros((e_n * r_n, h, s, s)).index_copy_(0, flat, sent_now)
            now = now.reshape(e_n, r_n, h, s, s)
            store[slot, envs] = now  # robots not observed send nothing (zeros)
            if len(begun):
                store[:, begun] = now[begun].unsqueeze(0)
        order, picked = self.heard()
        if not np.array_equal(picked[ready], neighbor_mask[ready] > 0):
            raise RuntimeError("the windows' neighbours and the shared forecasts' disagree")
        env_of, _ = np.nonzero(ready)
        sent = (self.step - self.delay) % self.length
        nbr = torch.from_numpy(order[ready]).to(device)  # (B, K); padding slots are masked
        at = torch.from_numpy(sent[env_of]).to(device)[:, None].expand_as(nbr)
        env = torch.from_numpy(env_of).to(device)[:, None].expand_as(nbr)
        return _fuse(model, out, self.pred[at, env, nbr], self.unc[at, env, nbr], rows)
