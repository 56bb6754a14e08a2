"""The Lagrange multiplier λ of MAPPO-Lagrangian (eq. 15): a gradient (Adam) or a PID update.

λ ≥ 0 is stepped once per training iteration from the measured cost c̄ against the limit ε.
Which statistic c̄ is (the mean per-step cost of the iteration's acting robots, as the
authors compare it, or an episode sum) is the trainer's choice; ε must be in the same unit.
The policy loss reads λ through `lagrangian_advantage` (coopuq.rl.losses).

- `AdamLagrangian` (OmniSafe's `common.lagrange.Lagrange`, the PPO-Lag update): λ is a torch
  parameter; each update is one Adam step on the loss −λ·(c̄ − ε), whose gradient ε − c̄
  raises λ while the cost exceeds the limit and lowers it below, then λ is clamped to
  [0, max]. Adam normalises the step, so λ moves by about `lr` per iteration whatever the
  cost's scale.
- `PIDLagrangian` (Stooke, Achiam and Abbeel, "Responsive safety in reinforcement learning
  by PID Lagrangian methods", ICML 2020, Algorithm 2; OmniSafe's `common.pid_lagrange`):
  with e = c̄ − ε, ẽ an EMA of e (α_p) and c̃ an EMA of c̄ (α_d),
      I ← max(0, I + ki·e),   λ = clamp(kp·ẽ + I + kd·max(0, c̃ − c̃_{d_delay ago}), 0, max).
  The integral alone is the gradient method; the proportional and derivative terms damp the
  overshoot and oscillation a plain multiplier shows. Unlike Adam, its steps scale with e:
  OmniSafe's gains were tuned for episode costs of order 25, so with per-step costs (here at
  most 0.16) the gains must grow accordingly or λ hardly moves.

Differences from OmniSafe, on purpose: the PID's λ starts at `init` (OmniSafe reports 0 until
the first update, with the integral starting at `init`) and is always clamped to `max`
(OmniSafe applies its penalty_max only when neither sum_norm nor diff_norm is set, and its
CPPO-PID default sets sum_norm, the 1 + λ division that `lagrangian_advantage` always does).

State: `state_dict()` holds 0-d and 1-d float64 tensors only (Adam's moments and step count
too), so it goes into a weights-only checkpoint, and a multiplier loaded from it continues
exactly as the one saved would have.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from coopuq import checks, limits

METHODS = ("adam", "pid")


@dataclass(frozen=True)
class LagrangeConfig:
    """λ's update (the `lagrange` options of algo=mappo_lag).

    Defaults: init, lr and the Adam optimiser are OmniSafe's PPO-Lag
    (configs/on-policy/PPOLag.yaml, lagrange_cfgs: lagrangian_multiplier_init 0.001,
    lambda_lr 0.035, lambda_optimizer Adam); max 100 is OmniSafe's CPPO-PID penalty_max
    (PPO-Lag's own upper bound is None there). The PID gains, delay and EMA factors are
    OmniSafe's CPPO-PID (configs/on-policy/CPPOPID.yaml; pid_kp 0.1, pid_ki 0.01, pid_kd 0.01,
    pid_d_delay 10, pid_delta_p_ema_alpha 0.95, pid_delta_d_ema_alpha 0.95). The authors used
    Adam with lr 1e-4, λ₀ = 0.1 and clamp 10, but their λ never reached the policy.
    """

    method: str = "adam"  # adam | pid
    # ε, in the unit of the statistic the trainer passes to update(): by default the mean
    # per-step cost of eq. 12 (the authors' statistic), which with the authors' constants at
    # Δt = 0.1 s is at most 0.16 (0.08 per term); the authors' ε = 1 could never bind.
    # Measured: the untrained CoopUQ policy (demo, direct-decoder predictor, 8 envs) costs
    # 0.0094 and 0.0099 per step in its first two iterations, so ε = 0.02 never bound; 0.005
    # asks the policy to halve it.
    cost_limit: float = 0.005
    init: float = 0.001  # λ₀ (OmniSafe PPO-Lag)
    lr: float = 0.035  # Adam's learning rate for λ (OmniSafe PPO-Lag)
    max: float = 100.0  # λ is clamped to [0, max] (OmniSafe CPPO-PID penalty_max)
    kp: float = 0.1  # PID proportional gain (OmniSafe CPPO-PID)
    ki: float = 0.01  # PID integral gain (OmniSafe CPPO-PID)
    kd: float = 0.01  # PID derivative gain (OmniSafe CPPO-PID)
    d_delay: int = 10  # iterations back the derivative compares against (OmniSafe CPPO-PID)
    p_ema_alpha: float = 0.95  # EMA factor of the error in the P term (OmniSafe CPPO-PID)
    d_ema_alpha: float = 0.95  # EMA factor of the cost in the D term (OmniSafe CPPO-PID)

    def __post_init__(self):
        checks.choice("method", self.method, METHODS)
        checks.number("cost_limit", self.cost_limit, maximum=limits.REWARD)
        checks.number("init", self.init, maximum=limits.COEFFICIENT)
        checks.number("lr", self.lr, strict=True, maximum=limits.LEARNING_RATE)
        checks.number("max", self.max, strict=True, maximum=limits.COEFFICIENT)
        if self.init > self.max:
            raise ValueError(f"init must be <= max ({self.max!r}), got {self.init!r}")
        for name in ("kp", "ki", "kd"):
            checks.number(name, getattr(self, name), maximum=limits.COEFFICIENT)
        checks.integer("d_delay", self.d_delay, minimum=1, maximum=limits.HISTORY)
        for name in ("p_ema_alpha", "d_ema_alpha"):
            if checks.number(name, getattr(self, name)) >= 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {getattr(self, name)!r}")


def _mean_cost(value) -> float:
    cost = checks.real_number(value.item() if isinstance(value, torch.Tensor) else value)
    if cost is None or not math.isfinite(cost):
        raise ValueError(f"the mean cost for the Lagrange update must be finite, got {value!r}")
    return cost


def _scalar(value: float) -> torch.Tensor:
    return torch.tensor(float(value), dtype=torch.float64)


def _check_keys(state: dict, keys: tuple[str, ...], owner: str) -> None:
    if not isinstance(state, dict) or set(state) != set(keys):
        got = sorted(state) if isinstance(state, dict) else type(state).__name__
        raise ValueError(f"{owner} state must have keys {sorted(keys)}, got {got}")


class AdamLagrangian:
    """λ as a torch parameter, one Adam step on −λ·(c̄ − ε) per update, clamped to [0, max]."""

    _KEYS = ("multiplier", "step", "exp_avg", "exp_avg_sq")

    def __init__(self, cfg: LagrangeConfig):
        self.cfg = cfg
        self.multiplier = torch.nn.Parameter(torch.tensor(float(cfg.init)))
        self._optimizer = torch.optim.Adam([self.multiplier], lr=cfg.lr)

    @property
    def value(self) -> float:
        return float(self.multiplier.detach())

    def update(self, mean_cost) -> float:
        """One Adam step from the iteration's measured cost; returns the new λ."""
        cost = _mean_cost(mean_cost)
        self._optimizer.zero_grad()
        loss = -self.multiplier * (cost - self.cfg.cost_limit)
        loss.backward()
        self._optimizer.step()
        with torch.no_grad():
            self.multiplier.clamp_(0.0, self.cfg.max)
        return self.value

    def state_dict(self) -> dict[str, torch.Tensor]:
        moments = self._optimizer.state.get(self.multiplier, {})
        zero = torch.zeros((), dtype=torch.float64)
        return {
            "multiplier": _scalar(self.value),
            "step": _scalar(float(moments["step"])) if moments else zero,
            "exp_avg": moments["exp_avg"].detach().double().clone() if moments else zero,
            "exp_avg_sq": moments["exp_avg_sq"].detach().double().clone() if moments else zero,
        }

    def load_state_dict(self, state: dict) -> None:
        _check_keys(state, self._KEYS, "AdamLagrangian")
        dtype = self.multiplier.dtype
        with torch.no_grad():
            self.multiplier.copy_(state["multiplier"].to(dtype))
        saved = self._optimizer.state_dict()
        if float(state["step"]) > 0:
            saved["state"] = {
                0: {
                    "step": torch.tensor(float(state["step"])),
                    "exp_avg": state["exp_avg"].to(dtype).reshape(()).clone(),
                    "exp_avg_sq": state["exp_avg_sq"].to(dtype).reshape(()).clone(),
                }
            }
        else:
            saved["state"] = {}
        self._optimizer.load_state_dict(saved)


class PIDLagrangian:
    """λ from a PID controller on the cost error (Stooke et al. 2020; OmniSafe's)."""

    _KEYS = ("multiplier", "integral", "error_ema", "cost_ema", "cost_history")

    def __init__(self, cfg: LagrangeConfig):
        self.cfg = cfg
        self._integral = float(cfg.init)
        self._error_ema = 0.0
        self._cost_ema = 0.0
        self._cost_history = [0.0]  # c̃ of the last d_delay updates, oldest first
        self._multiplier = float(cfg.init)

    @property
    def value(self) -> float:
        return self._multiplier

    def update(self, mean_cost) -> float:
        """One PID step from the iteration's measured cost; returns the new λ."""
        cfg = self.cfg
        cost = _mean_cost(mean_cost)
        error = cost - cfg.cost_limit
        self._integral = max(0.0, self._integral + cfg.ki * error)
        self._error_ema = cfg.p_ema_alpha * self._error_ema + (1.0 - cfg.p_ema_alpha) * error
        self._cost_ema = cfg.d_ema_alpha * self._cost_ema + (1.0 - cfg.d_ema_alpha) * cost
        rise = max(0.0, self._cost_ema - self._cost_history[0])
        output = cfg.kp * self._error_ema + self._integral + cfg.kd * rise
        self._multiplier = min(max(0.0, output), cfg.max)
        self._cost_history = (self._cost_history + [self._cost_ema])[-cfg.d_delay :]
        return self._multiplier

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {
            "multiplier": _scalar(self._multiplier),
            "integral": _scalar(self._integral),
            "error_ema": _scalar(self._error_ema),
            "cost_ema": _scalar(self._cost_ema),
            "cost_history": torch.tensor(self._cost_history, dtype=torch.float64),
        }

    def load_state_dict(self, state: dict) -> None:
        _check_keys(state, self._KEYS, "PIDLagrangian")
        history = [float(c) for c in state["cost_history"].reshape(-1)]
        if not 1 <= len(history) <= self.cfg.d_delay:
            raise ValueError(
                f"PIDLagrangian cost_history must hold 1 to d_delay ({self.cfg.d_delay}) "
                f"values, got {len(history)}"
            )
        self._multiplier = float(state["multiplier"])
        self._integral = float(state["integral"])
        self._error_ema = float(state["error_ema"])
        self._cost_ema = float(state["cost_ema"])
        self._cost_history = history


def make_lagrangian(cfg: LagrangeConfig) -> AdamLagrangian | PIDLagrangian:
    """The multiplier `cfg.method` names."""
    return AdamLagrangian(cfg) if cfg.method == "adam" else PIDLagrangian(cfg)
