"""Value normalisation as MAPPO's ValueNorm (marlbenchmark/on-policy, utils/valuenorm.py).

The critic learns targets in normalised units: the trainer updates the running statistics
with each minibatch's returns, trains the critic on `normalize(returns)`, and turns the
critic's outputs back into returns with `denormalize` before GAE (MAPPO's `cal_value_loss`
and `compute_returns`). A reward critic and a cost critic each have their own.

Statistics (scalars, float64 here; MAPPO keeps float32): exponential running means of x and
x² with β = 0.99999 per update (MAPPO's default, per_element_update off), debiased by the
running weight as Adam debiases its moments; the variance is clamped at 1e-2 and the
debiasing weight at 1e-5, both as MAPPO does. Before any update the debiased statistics are
0 / 1e-5 = 0 and the variance 1e-2, as in MAPPO.
"""

from __future__ import annotations

import math

import torch

BETA = 0.99999  # MAPPO ValueNorm default
DEBIAS_EPS = 1e-5  # MAPPO ValueNorm epsilon: floor of the debiasing weight
VAR_FLOOR = 1e-2  # MAPPO clamps the debiased variance at this


class ValueNormalizer:
    """Running mean and variance of value targets; normalises and denormalises any shape."""

    _KEYS = ("running_mean", "running_mean_sq", "debiasing_term")

    def __init__(self, beta: float = BETA):
        if not 0.0 < beta < 1.0:
            raise ValueError(f"beta must be in (0, 1), got {beta!r}")
        self.beta = float(beta)
        self.running_mean = torch.zeros((), dtype=torch.float64)
        self.running_mean_sq = torch.zeros((), dtype=torch.float64)
        self.debiasing_term = torch.zeros((), dtype=torch.float64)

    def mean_var(self) -> tuple[float, float]:
        """The debiased running mean and variance (variance at least 1e-2)."""
        weight = max(float(self.debiasing_term), DEBIAS_EPS)
        mean = float(self.running_mean) / weight
        mean_sq = float(self.running_mean_sq) / weight
        return mean, max(mean_sq - mean**2, VAR_FLOOR)

    @torch.no_grad()
    def update(self, x, valid=None) -> None:
        """Fold the mean of `x` and of x² over its valid entries (all, when `valid` is None)
        into the running statistics, one step of weight 1 − β. Nothing valid: no change."""
        values = torch.as_tensor(x).detach().to("cpu", torch.float64)
        if valid is not None:
            mask = torch.as_tensor(valid).detach().to("cpu").bool()
            if mask.shape != values.shape:
                raise ValueError(
                    f"valid must have the shape of x {tuple(values.shape)}, got {tuple(mask.shape)}"
                )
            values = values[mask]
        if values.numel() == 0:
            return
        beta = self.beta
        self.running_mean = self.running_mean * beta + values.mean() * (1.0 - beta)
        self.running_mean_sq = self.running_mean_sq * beta + (values**2).mean() * (1.0 - beta)
        self.debiasing_term = self.debiasing_term * beta + (1.0 - beta)

    def normalize(self, x):
        """(x − mean) / std, in x's type (tensor or numpy array) and float dtype."""
        mean, var = self.mean_var()
        return (x - mean) / math.sqrt(var)

    def denormalize(self, x):
        """x · std + mean, in x's type (tensor or numpy array) and float dtype."""
        mean, var = self.mean_var()
        return x * math.sqrt(var) + mean

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {name: getattr(self, name).clone() for name in self._KEYS}

    def load_state_dict(self, state: dict) -> None:
        if not isinstance(state, dict) or set(state) != set(self._KEYS):
            got = sorted(state) if isinstance(state, dict) else type(state).__name__
            raise ValueError(f"ValueNormalizer state must have keys {list(self._KEYS)}, got {got}")
        for name in self._KEYS:
            setattr(self, name, torch.as_tensor(state[name]).to("cpu", torch.float64).reshape(()))
