"""Generalised advantage estimation (GAE) over a rollout, and advantage normalisation.

Arrays are numpy, shaped (T, N): T steps of a rollout, N columns (one per robot of every
environment). Torch tensors and lists are accepted and read as numpy; the arithmetic is
float64 and the results are float64 arrays (the caller casts when it builds tensors).

Row t is the transition from observation t: reward r_t, value V_t = V(o_t) and
next_values[t] = V(o_{t+1}), the value of the observation after step t, which the collector
fills from the next row or, at the end of the rollout or at a timeout, from the final
observation. How each row ends:

- `terminated[t]` (goal or collision): the episode is over, so nothing is bootstrapped,
  δ_t = r_t − V_t, and the λ-chain stops there.
- `truncated[t]` (the 40 s timeout, or a reset the trainer forces): the episode could have
  gone on, so δ_t = r_t + γ·next_values[t] − V_t bootstraps from the value, but the chain
  stops there too (the next row belongs to another episode). Termination wins where both
  are set.
- `valid[t]` False (the robot does not act at t: it is done and waits for the others, or its
  environment is resetting): advantage 0, return = value, and nothing links through it.

Sources: Schulman et al., "High-dimensional continuous control using generalized advantage
estimation" (2016), eq. 16; time limits as in Pardo et al., "Time limits in reinforcement
learning" (2018). MAPPO's reference buffer (marlbenchmark/on-policy, SharedReplayBuffer.
compute_returns) computes the same recursion from masks; with its `use_proper_time_limits`
it zeroes the advantage of a timed-out step instead of bootstrapping it.
"""

from __future__ import annotations

import numpy as np


def _as_float(name: str, value, shape: tuple[int, ...] | None = None) -> np.ndarray:
    array = np.asarray(_numpy(value), dtype=np.float64)
    if array.ndim != 2 or (shape is not None and array.shape != shape):
        want = "(T, N)" if shape is None else str(shape)
        raise ValueError(f"{name} must have shape {want}, got {array.shape}")
    return array


def _as_bool(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(_numpy(value)).astype(bool)
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    return array


def _numpy(value):
    """A torch tensor as numpy (on the CPU, out of autograd); anything else as it is."""
    if hasattr(value, "detach") and hasattr(value, "cpu"):
        return value.detach().cpu().numpy()
    return value


def gae(
    rewards,
    values,
    next_values,
    terminated,
    truncated,
    valid,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """GAE(γ, λ) advantages and λ-returns of a rollout, every input (T, N).

    A_t = δ_t + γ·λ·(1 − done_t)·A_{t+1}, with δ_t as the module docstring says per row kind,
    done_t = terminated_t or truncated_t, A_T = 0 past the last row (whose δ bootstraps from
    next_values[T − 1]), and A_t = 0 where valid_t is False. Returns
    (advantages, returns) with returns = advantages + values, both (T, N) float64; an
    invalid row's return is its value.
    """
    if not (0.0 <= gamma <= 1.0 and 0.0 <= lam <= 1.0):
        raise ValueError(f"gamma and lam must be in [0, 1], got gamma={gamma!r}, lam={lam!r}")
    r = _as_float("rewards", rewards)
    shape = r.shape
    v = _as_float("values", values, shape)
    v_next = _as_float("next_values", next_values, shape)
    term = _as_bool("terminated", terminated, shape)
    trunc = _as_bool("truncated", truncated, shape)
    ok = _as_bool("valid", valid, shape)

    bootstrap = np.where(term, 0.0, gamma * v_next)
    # A terminated or invalid row's next_values may hold anything (a reset's value, garbage):
    # np.where keeps it out of δ even when it is inf or NaN.
    delta = np.where(ok, r + bootstrap - v, 0.0)
    carry = gamma * lam * ~(term | trunc)
    advantages = np.zeros(shape)
    running = np.zeros(shape[1])
    for t in range(shape[0] - 1, -1, -1):
        running = np.where(ok[t], delta[t] + carry[t] * running, 0.0)
        advantages[t] = running
    return advantages, advantages + v


def normalize_advantages(advantages, valid, eps: float = 1e-8) -> np.ndarray:
    """(A − mean) / (std + eps) with mean and std over the valid entries only (population std,
    as MAPPO's np.nanstd over active steps; MAPPO adds 1e-5, the brief of issue 10 asks 1e-8).
    Any shape; invalid entries come back as 0. With no valid entry, all zeros. float64."""
    adv = np.asarray(_numpy(advantages), dtype=np.float64)
    ok = np.asarray(_numpy(valid)).astype(bool)
    if ok.shape != adv.shape:
        raise ValueError(f"valid must have the shape of advantages {adv.shape}, got {ok.shape}")
    if not ok.any():
        return np.zeros_like(adv)
    chosen = adv[ok]
    mean = chosen.mean()
    std = chosen.std()
    return np.where(ok, (adv - mean) / (std + eps), 0.0)
