"""The losses of MAPPO and MAPPO-Lagrangian (eq. 15), and the two diagnostics PPO logs.

Small pure torch functions. Every per-sample input has one shape, any shape (B,) or
(L, B) ...: log-probabilities are of the whole action (summed over its dimensions), `valid`
is 1/0 or bool (a robot that does not act at a step contributes nothing), and a mean "over
valid" is sum(x·valid) / max(sum(valid), 1), so an all-invalid minibatch gives 0, not NaN.

Sources: PPO, Schulman et al. 2017 (eq. 7); MAPPO's reference implementation,
marlbenchmark/on-policy (`R_MAPPO.ppo_update`, `cal_value_loss`, `utils.util.huber_loss`);
OmniSafe's PPO-Lag (`PPOLag._compute_adv_surrogate`).
"""

from __future__ import annotations

import math

import torch


def masked_mean(x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of `x` over the entries where `valid` is set (0-d tensor; 0 when none is)."""
    weight = valid.to(x.dtype)
    return (x * weight).sum() / weight.sum().clamp(min=1.0)


def clipped_surrogate(
    logp_new: torch.Tensor,
    logp_old: torch.Tensor,
    adv: torch.Tensor,
    clip: float,
    valid: torch.Tensor,
) -> torch.Tensor:
    """PPO's clipped surrogate as a loss to minimise (PPO eq. 7, negated; MAPPO's
    policy_action_loss with active masks):

        L = −mean_valid[min(ρ·A, clip(ρ, 1 − ε, 1 + ε)·A)],   ρ = exp(logp_new − logp_old)

    logp_new (requires grad), logp_old, adv, valid: one shape. Returns a 0-d tensor. The
    gradient vanishes where the clipped term is the smaller one (ρ > 1 + ε with A > 0,
    ρ < 1 − ε with A < 0).
    """
    ratio = torch.exp(logp_new - logp_old)
    unclipped = ratio * adv
    clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv
    return -masked_mean(torch.min(unclipped, clipped), valid)


def huber(error: torch.Tensor, delta: float) -> torch.Tensor:
    """Huber loss per entry: e²/2 where |e| ≤ δ, δ·(|e| − δ/2) beyond (MAPPO's huber_loss)."""
    abs_error = error.abs()
    return torch.where(abs_error <= delta, 0.5 * error**2, delta * (abs_error - 0.5 * delta))


def value_loss(
    values: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    clip: float,
    huber_delta: float,
    valid: torch.Tensor,
) -> torch.Tensor:
    """MAPPO's clipped value loss (`cal_value_loss` with use_clipped_value_loss and
    use_huber_loss; δ = 10 there):

        V_clip = V_old + clip(V − V_old, −ε, ε)
        L = mean_valid[max(huber(R − V, δ), huber(R − V_clip, δ))]

    values (requires grad), old_values (the critic's output when the rollout was collected),
    returns: one shape, all in the critic's units (with value normalisation, `returns` is
    ValueNormalizer.normalize of the GAE returns, as MAPPO does). Returns a 0-d tensor; the
    value coefficient (0.5) is the caller's.
    """
    clipped = old_values + torch.clamp(values - old_values, -clip, clip)
    loss_unclipped = huber(returns - values, huber_delta)
    loss_clipped = huber(returns - clipped, huber_delta)
    return masked_mean(torch.max(loss_unclipped, loss_clipped), valid)


def lagrangian_advantage(adv_r: torch.Tensor, adv_c: torch.Tensor, lam: float) -> torch.Tensor:
    """The advantage of the Lagrangian (eq. 15) that the policy loss uses:
    (A_r − λ·A_c) / (1 + λ), as OmniSafe's PPO-Lag and CPPO-PID compute it (the 1 + λ keeps
    the advantage's scale as λ grows). adv_r, adv_c: one shape; λ ≥ 0 a number (a tensor is
    read as its value: no gradient reaches λ through the policy loss). Returns adv_r's shape.

    The authors' code passes the reward advantage where the cost advantage belongs, so their
    cost never reached the policy; here A_c is the cost critic's.
    """
    lam = float(lam)
    if not (math.isfinite(lam) and lam >= 0.0):
        raise ValueError(f"the Lagrange multiplier must be a finite number >= 0, got {lam!r}")
    return (adv_r - lam * adv_c) / (1.0 + lam)


@torch.no_grad()
def approx_kl(logp_new: torch.Tensor, logp_old: torch.Tensor, valid: torch.Tensor) -> float:
    """KL(π_old ‖ π_new) estimated from the old policy's samples, mean over valid:
    E[(ρ − 1) − log ρ] (Schulman's k3 estimator, "Approximating KL divergence", 2020; the one
    CleanRL's PPO logs): unbiased and never negative. A float."""
    log_ratio = logp_new - logp_old
    return float(masked_mean(torch.expm1(log_ratio) - log_ratio, valid))


@torch.no_grad()
def clip_fraction(
    logp_new: torch.Tensor, logp_old: torch.Tensor, clip: float, valid: torch.Tensor
) -> float:
    """The fraction of valid samples whose ratio ρ lies outside [1 − ε, 1 + ε]. A float."""
    ratio = torch.exp(logp_new - logp_old)
    outside = ((ratio - 1.0).abs() > clip).to(ratio.dtype)
    return float(masked_mean(outside, valid))
