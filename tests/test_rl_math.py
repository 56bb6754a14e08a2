"""MAPPO and MAPPO-Lagrangian math (coopuq.rl.returns, losses, lagrange, normalizer), against
numbers worked by hand here or brute-force references, not against the code's own formulas."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
import torch

from coopuq.rl.lagrange import AdamLagrangian, LagrangeConfig, PIDLagrangian, make_lagrangian
from coopuq.rl.losses import (
    approx_kl,
    clip_fraction,
    clipped_surrogate,
    lagrangian_advantage,
    value_loss,
)
from coopuq.rl.normalizer import ValueNormalizer
from coopuq.rl.returns import gae, normalize_advantages

# --- GAE -------------------------------------------------------------------------------------


def test_gae_hand_worked_truncation_termination_invalid():
    # γ = λ = 0.5, so γλ = 0.25. Two columns of six rows.
    # Column 0: t1 truncated (bootstraps, chain cut), t3 terminated (no bootstrap, its
    #   next value 100 ignored), t4 invalid (reward 5 ignored), t5 the last row.
    #   δ0 = 1 + 0.5·4 − 2 = 1      δ1 = 1 + 0.5·8 − 4 = 1     δ2 = 2 + 0.5·2 − 1 = 2
    #   δ3 = −1 − 2 = −3            δ5 = 1 + 0.5·4 − 2 = 1
    #   A5 = 1, A4 = 0, A3 = −3, A2 = 2 + 0.25·(−3) = 1.25, A1 = 1, A0 = 1 + 0.25·1 = 1.25
    # Column 1: t0 invalid (its env resetting), t3 truncated, t4 terminated, t5 invalid.
    #   δ1 = 1 + 0.5·2 − 0 = 2      δ2 = 0 + 0.5·2 − 2 = −1    δ3 = 0 + 0.5·4 − 2 = 0
    #   δ4 = 2 − 0 = 2
    #   A5 = 0, A4 = 2, A3 = 0, A2 = −1 + 0.25·0 = −1, A1 = 2 + 0.25·(−1) = 1.75, A0 = 0
    rewards = np.array([[1, 7], [1, 1], [2, 0], [-1, 0], [5, 2], [1, 0]], dtype=float)
    values = np.array([[2, 1], [4, 0], [1, 2], [2, 2], [3, 0], [2, 5]], dtype=float)
    next_values = np.array([[4, 0], [8, 2], [2, 2], [100, 4], [2, 0], [4, 9]], dtype=float)
    terminated = np.zeros((6, 2), bool)
    truncated = np.zeros((6, 2), bool)
    valid = np.ones((6, 2), bool)
    truncated[1, 0] = terminated[3, 0] = True
    truncated[3, 1] = terminated[4, 1] = True
    valid[4, 0] = valid[0, 1] = valid[5, 1] = False

    adv, ret = gae(rewards, values, next_values, terminated, truncated, valid, 0.5, 0.5)

    expected_adv = np.array([[1.25, 0], [1, 1.75], [1.25, -1], [-3, 0], [0, 2], [1, 0]])
    np.testing.assert_allclose(adv, expected_adv, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ret, expected_adv + values, rtol=0, atol=1e-12)
    assert ret[4, 0] == 3 and ret[5, 1] == 5  # invalid rows: return = value
    assert adv.dtype == np.float64 and ret.dtype == np.float64


def test_gae_lambda_one_is_the_monte_carlo_return():
    # λ = 1, an episode that terminates on its last row: returns are Σ γ^k r_{t+k}, whatever
    # the values are (they telescope away).
    rng = np.random.default_rng(3)
    rewards = rng.normal(size=(7, 3))
    values = rng.normal(size=(7, 3))
    next_values = np.vstack([values[1:], rng.normal(size=(1, 3))])
    terminated = np.zeros((7, 3), bool)
    terminated[-1] = True
    none = np.zeros((7, 3), bool)
    gamma = 0.9
    _, ret = gae(rewards, values, next_values, terminated, none, ~none, gamma, 1.0)
    discounted = [sum(gamma**k * rewards[t + k] for k in range(7 - t)) for t in range(7)]
    np.testing.assert_allclose(ret, np.array(discounted), rtol=0, atol=1e-12)


def test_gae_matches_the_brute_force_sum_of_discounted_deltas():
    # A_t = Σ_l (γλ)^l δ_{t+l}, summed until the row that ends the chain (inclusive).
    rng = np.random.default_rng(5)
    T, N, gamma, lam = 12, 4, 0.99, 0.95
    rewards, values, next_values = (rng.normal(size=(T, N)) for _ in range(3))
    terminated = rng.random((T, N)) < 0.15
    truncated = rng.random((T, N)) < 0.15
    valid = np.ones((T, N), bool)
    adv, _ = gae(rewards, values, next_values, terminated, truncated, valid, gamma, lam)
    for n in range(N):
        for t in range(T):
            total, k = 0.0, t
            while k < T:
                boot = 0.0 if terminated[k, n] else gamma * next_values[k, n]
                total += (gamma * lam) ** (k - t) * (rewards[k, n] + boot - values[k, n])
                if terminated[k, n] or truncated[k, n]:
                    break
                k += 1
            assert adv[t, n] == pytest.approx(total, abs=1e-12)


def test_gae_accepts_tensors_and_refuses_bad_shapes():
    ones = torch.ones(3, 2)
    flags = torch.zeros(3, 2, dtype=torch.bool)
    adv, _ = gae(ones, ones, ones, flags, flags, ~flags, 0.99, 0.95)
    assert isinstance(adv, np.ndarray) and adv.shape == (3, 2)
    with pytest.raises(ValueError, match="values must have shape"):
        gae(np.ones((3, 2)), np.ones((3, 1)), np.ones((3, 2)), flags, flags, ~flags, 0.9, 0.9)
    with pytest.raises(ValueError, match="gamma"):
        gae(ones, ones, ones, flags, flags, ~flags, 1.5, 0.9)


def test_normalize_advantages_uses_valid_entries_only():
    adv = np.array([[1.0, 1000.0], [3.0, 5.0]])
    valid = np.array([[True, False], [True, True]])
    out = normalize_advantages(adv, valid)
    # valid values 1, 3, 5: mean 3, population std sqrt(8/3)
    std = math.sqrt(8 / 3)
    np.testing.assert_allclose(out, [[-2 / std, 0.0], [0.0, 2 / std]], atol=1e-7)
    assert np.all(normalize_advantages(adv, np.zeros((2, 2), bool)) == 0)


# --- PPO losses ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "ratio, advantage, objective, has_gradient",
    [
        (1.1, 2.0, 1.1 * 2.0, True),  # inside the clip: ρA
        (1.1, -2.0, 1.1 * -2.0, True),
        (1.5, 2.0, 1.2 * 2.0, False),  # above, A > 0: clipped at (1 + ε)A, no gradient
        (1.5, -2.0, 1.5 * -2.0, True),  # above, A < 0: min keeps ρA (pessimistic)
        (0.5, 2.0, 0.5 * 2.0, True),  # below, A > 0: min keeps ρA
        (0.5, -2.0, 0.8 * -2.0, False),  # below, A < 0: clipped at (1 − ε)A, no gradient
    ],
)
def test_clipped_surrogate_closed_form(ratio, advantage, objective, has_gradient):
    logp_old = torch.tensor([-1.3, 0.7], dtype=torch.float64)
    logp_new = (logp_old + math.log(ratio)).requires_grad_(True)
    adv = torch.tensor([advantage, 99.0], dtype=torch.float64)  # the second row is invalid
    valid = torch.tensor([1.0, 0.0], dtype=torch.float64)
    loss = clipped_surrogate(logp_new, logp_old, adv, 0.2, valid)
    assert loss.item() == pytest.approx(-objective, abs=1e-12)
    loss.backward()
    expected_grad = -ratio * advantage if has_gradient else 0.0  # d(−ρA)/d logp = −ρA
    assert logp_new.grad[0].item() == pytest.approx(expected_grad, abs=1e-12)
    assert logp_new.grad[1].item() == 0.0


def test_clipped_surrogate_means_over_valid_rows():
    logp = torch.zeros(3)
    adv, valid = torch.tensor([1.0, 3.0, 1e6]), torch.tensor([1, 1, 0])
    loss = clipped_surrogate(logp, logp, adv, 0.2, valid)
    assert loss.item() == pytest.approx(-2.0)
    assert clipped_surrogate(logp, logp, torch.ones(3), 0.2, torch.zeros(3)).item() == 0.0


@pytest.mark.parametrize(
    "old, new, target, expected, gradient_flows",
    [
        # V_clip = 0 + clip(1, ±0.2) = 0.2: huber(0.8) = 0.32 > huber(0) = 0, the clipped term
        # wins, and it does not depend on V
        (0.0, 1.0, 1.0, 0.32, False),
        (0.0, 0.1, 1.0, 0.5 * 0.9**2, True),  # inside the clip: both terms equal
        (0.0, 0.0, 30.0, 10.0 * (30.0 - 5.0), True),  # |e| = 30 > δ = 10: linear Huber
        # V_clip = 0.2: huber(−1.2) = 0.72 < huber(−2) = 2, the unclipped term wins
        (0.0, 1.0, -1.0, 2.0, True),
    ],
)
def test_value_loss_clipped_and_unclipped(old, new, target, expected, gradient_flows):
    values = torch.tensor([new, 123.0], dtype=torch.float64, requires_grad=True)
    old_values = torch.tensor([old, 0.0], dtype=torch.float64)
    returns = torch.tensor([target, -50.0], dtype=torch.float64)
    valid = torch.tensor([True, False])
    loss = value_loss(values, old_values, returns, 0.2, 10.0, valid)
    assert loss.item() == pytest.approx(expected, abs=1e-12)
    loss.backward()
    assert (values.grad[0].item() != 0.0) == gradient_flows
    assert values.grad[1].item() == 0.0


def test_lagrangian_advantage_hand_values():
    adv_r, adv_c = torch.tensor([3.0, -1.0]), torch.tensor([1.0, 2.0])
    torch.testing.assert_close(lagrangian_advantage(adv_r, adv_c, 1.0), torch.tensor([1.0, -1.5]))
    torch.testing.assert_close(lagrangian_advantage(adv_r, adv_c, 0.0), adv_r)
    torch.testing.assert_close(
        lagrangian_advantage(adv_r, adv_c, torch.tensor(3.0)), torch.tensor([0.0, -1.75])
    )
    with pytest.raises(ValueError, match="Lagrange multiplier"):
        lagrangian_advantage(adv_r, adv_c, -0.5)


def _policy_gradient(adv_c: torch.Tensor, lam: float) -> torch.Tensor:
    """∇_W of the clipped surrogate of a tiny linear Gaussian policy, advantage eq. 15's."""
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(16, 3, generator=gen, dtype=torch.float64)
    actions = torch.randn(16, 2, generator=gen, dtype=torch.float64)
    adv_r = torch.randn(16, generator=gen, dtype=torch.float64)
    weight = torch.nn.Parameter(0.1 * torch.randn(2, 3, generator=gen, dtype=torch.float64))
    dist = torch.distributions.Normal(obs @ weight.T, 0.5)
    logp = dist.log_prob(actions).sum(-1)
    adv = lagrangian_advantage(adv_r, adv_c, lam)
    loss = clipped_surrogate(logp, logp.detach(), adv, 0.2, torch.ones(16))
    (grad,) = torch.autograd.grad(loss, weight)
    return grad


def test_the_cost_advantage_reaches_the_policy_gradient():
    # The authors' defect: their policy loss was handed the reward advantage as the cost
    # advantage, so no cost ever steered the policy. Here two cost advantages must give two
    # gradients once λ > 0, and the same gradient while λ = 0.
    gen = torch.Generator().manual_seed(1)
    cost_a = torch.randn(16, generator=gen, dtype=torch.float64)
    cost_b = torch.randn(16, generator=gen, dtype=torch.float64)
    assert not torch.allclose(_policy_gradient(cost_a, 0.5), _policy_gradient(cost_b, 0.5))
    assert torch.equal(_policy_gradient(cost_a, 0.0), _policy_gradient(cost_b, 0.0))


def test_approx_kl_and_clip_fraction_hand_values():
    logp_old = torch.zeros(4)
    ratios = torch.tensor([1.1, 1.5, 0.5, 2.0])
    logp_new = torch.log(ratios)
    valid = torch.tensor([1.0, 1.0, 1.0, 0.0])
    # k3 = (ρ − 1) − log ρ, mean over the three valid rows
    k3 = [(r - 1) - math.log(r) for r in (1.1, 1.5, 0.5)]
    assert approx_kl(logp_new, logp_old, valid) == pytest.approx(sum(k3) / 3, rel=1e-5)
    assert approx_kl(logp_old, logp_old, valid) == 0.0
    assert clip_fraction(logp_new, logp_old, 0.2, valid) == pytest.approx(2 / 3)


# --- the Lagrange multiplier -----------------------------------------------------------------


@pytest.mark.parametrize("method", ["adam", "pid"])
def test_lambda_rises_above_the_limit_and_falls_to_zero_below(method):
    # ε in the middle of the costs measured, so that rising and falling weigh the same
    lagrange = make_lagrangian(LagrangeConfig(method=method, cost_limit=0.25))
    assert lagrange.value == pytest.approx(0.001)
    rising = [lagrange.update(0.5) for _ in range(20)]
    assert all(b > a for a, b in zip([0.001] + rising, rising, strict=False))
    falling = [lagrange.update(0.0) for _ in range(200)]
    assert falling[-1] == 0.0  # clamped at zero, not below
    assert min(falling) >= 0.0


def test_adam_lambda_steps_by_about_lr_and_clamps_at_max():
    lagrange = AdamLagrangian(LagrangeConfig(cost_limit=0.1, lr=0.035, max=0.05))
    # Adam's first step is lr·g/(|g| + eps): 0.035 upwards, whatever the size of the excess
    assert lagrange.update(0.2) == pytest.approx(0.001 + 0.035, abs=1e-6)
    assert lagrange.update(5.0) == pytest.approx(0.05)  # clamped at max
    fresh = AdamLagrangian(LagrangeConfig(cost_limit=0.1))
    assert fresh.update(0.0) == 0.0  # 0.001 − 0.035, clamped


def test_pid_lambda_first_step_by_hand():
    cfg = LagrangeConfig(method="pid", cost_limit=0.02)  # kp 0.1, ki 0.01, kd 0.01, α 0.95
    # e = 1.02 − 0.02 = 1; I = 0.001 + 0.01·1 = 0.011; ẽ = 0.05·1 = 0.05;
    # c̃ = 0.05·1.02 = 0.051, D = max(0, 0.051 − 0) = 0.051
    # λ = 0.1·0.05 + 0.011 + 0.01·0.051 = 0.01651
    assert PIDLagrangian(cfg).update(1.02) == pytest.approx(0.01651, abs=1e-12)


def test_pid_integral_does_not_wind_up_below_zero():
    # I only: a long stretch under the limit must not bank credit (I = max(0, I + ki·e)), so
    # the first iteration over the limit raises λ at once: 0.01·(0.5 − 0.25) = 0.0025.
    cfg = LagrangeConfig(method="pid", cost_limit=0.25, init=0.0, kp=0.0, kd=0.0)
    lagrange = PIDLagrangian(cfg)
    assert [lagrange.update(0.0) for _ in range(100)][-1] == 0.0
    assert lagrange.update(0.5) == pytest.approx(0.0025, abs=1e-15)


@pytest.mark.parametrize("method", ["adam", "pid"])
def test_lagrangian_state_round_trips_through_a_weights_only_checkpoint(method):
    cfg = LagrangeConfig(method=method, d_delay=3)
    costs = [0.3, 0.1, 0.0, 0.4, 0.05, 0.2, 0.0, 0.0]
    original = make_lagrangian(cfg)
    for c in costs[:4]:
        original.update(c)
    buffer = io.BytesIO()
    torch.save(original.state_dict(), buffer)
    buffer.seek(0)
    resumed = make_lagrangian(cfg)
    resumed.load_state_dict(torch.load(buffer, weights_only=True))
    assert resumed.value == original.value
    assert [resumed.update(c) for c in costs[4:]] == [original.update(c) for c in costs[4:]]
    with pytest.raises(ValueError, match="state must have keys"):
        resumed.load_state_dict({"multiplier": torch.tensor(1.0)})


def test_lagrangian_refuses_a_nan_cost():
    for method in ("adam", "pid"):
        with pytest.raises(ValueError, match="must be finite"):
            make_lagrangian(LagrangeConfig(method=method)).update(float("nan"))


@pytest.mark.parametrize(
    "field, value",
    [
        ("method", "sgd"),
        ("cost_limit", -0.1),
        ("init", float("nan")),
        ("lr", 0.0),
        ("max", -1.0),
        ("kp", -0.1),
        ("d_delay", 0),
        ("d_delay", 2.5),
        ("p_ema_alpha", 1.0),
        ("d_ema_alpha", True),
    ],
)
def test_lagrange_config_names_the_bad_field(field, value):
    with pytest.raises(ValueError, match=rf"^{field} must") as err:
        LagrangeConfig(**{field: value})
    assert "\n" not in str(err.value)


def test_lagrange_config_init_above_max():
    with pytest.raises(ValueError, match="init must be <= max"):
        LagrangeConfig(init=5.0, max=1.0)


# --- value normalisation ---------------------------------------------------------------------


def test_value_normalizer_debiased_statistics_by_hand():
    norm = ValueNormalizer()
    # One update: running mean = (1 − β)·2, debiasing = 1 − β, so the mean is exactly 2; mean
    # square (1 + 9)/2 = 5, variance 5 − 4 = 1. The invalid 100 does not count.
    norm.update(torch.tensor([1.0, 3.0, 100.0]), valid=torch.tensor([1, 1, 0]))
    mean, var = norm.mean_var()
    assert mean == pytest.approx(2.0, abs=1e-9) and var == pytest.approx(1.0, abs=1e-7)
    x = torch.tensor([3.0, -1.0])
    torch.testing.assert_close(norm.normalize(x), torch.tensor([1.0, -3.0]))
    torch.testing.assert_close(norm.denormalize(norm.normalize(x)), x)
    assert isinstance(norm.normalize(np.array([3.0])), np.ndarray)


def test_value_normalizer_before_updates_and_variance_floor():
    norm = ValueNormalizer()
    assert norm.mean_var() == (0.0, 1e-2)  # MAPPO's: mean 0, variance clamped at 1e-2
    norm.update(torch.full((4,), 7.0))
    assert norm.mean_var() == pytest.approx((7.0, 1e-2))


def test_value_normalizer_state_round_trip():
    norm = ValueNormalizer()
    for k in range(3):
        norm.update(torch.arange(5.0) * (k + 1))
    buffer = io.BytesIO()
    torch.save(norm.state_dict(), buffer)
    buffer.seek(0)
    resumed = ValueNormalizer()
    resumed.load_state_dict(torch.load(buffer, weights_only=True))
    assert resumed.mean_var() == norm.mean_var()
    with pytest.raises(ValueError, match="state must have keys"):
        resumed.load_state_dict({})
