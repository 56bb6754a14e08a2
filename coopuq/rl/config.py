"""The options of policy training: the `algo`, `policy` and `rl` nodes (and `cost`, `net`).

- `algo` (AlgoConfig; conf/algo/{mappo,mappo_lag}.yaml): MAPPO's settings, with the authors'
  values as defaults (authors_code_facts.md, "MAPPO settings in effect"), and the Lagrange
  multiplier of MAPPO-Lagrangian (eq. 15).
- `policy` (PolicyConfig; conf/policy/<method>.yaml, one per Table II method): what the policy
  observes and which algorithm trains it. The predictor's cooperation is `fusion.mode`.
- `rl` (RLConfig): the training run itself (world, environments, budget, checkpoints, seed).
- `cost` (coopuq.rl.cost.CostConfig): the constants of eq. 12.
- `net` (coopuq.models.policy.PolicyNetConfig; presets smoke/demo/paper): the widths.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch

from coopuq import checks, limits
from coopuq.models.sogmp import DECODERS
from coopuq.rl.decisions import check_interval
from coopuq.rl.lagrange import LagrangeConfig
from coopuq.rl.observations import ObservationConfig
from coopuq.rl.teacher import TeacherConfig
from coopuq.sim.scenarios import scenario_path

ALGORITHMS = ("mappo", "mappo_lag")
OBSERVATIONS = ("perception", "prediction", "uncertainty")
LOGGERS = ("csv", "wandb")
BASELINE_METHODS = ("navmesh", "orca")  # policy=navmesh|orca: planners, evaluated as they are


@dataclass(frozen=True)
class AlgoConfig:
    """MAPPO (and MAPPO-Lagrangian with name=mappo_lag); defaults as the authors ran MAPPO."""

    name: str = "mappo"
    lr: float = 5e-4  # actor and critic, decayed linearly to 0 over the run
    lr_decay: bool = True
    adam_eps: float = 1e-5
    epochs: int = 5
    minibatches: int = 10
    chunk: int = 20  # recurrent chunk length (steps); 2 s at our 10 Hz, 4 s at the authors' 5 Hz
    clip: float = 0.2
    entropy: float = 0.01
    value_coef: float = 0.5
    huber_delta: float = 10.0
    value_clip: bool = True
    max_grad_norm: float = 0.5
    gamma: float = 0.99
    gae_lambda: float = 0.95
    value_norm: bool = True
    advantage_norm: bool = True
    lagrange: LagrangeConfig = field(default_factory=LagrangeConfig)  # mappo_lag only

    def __post_init__(self):
        checks.choice("algo.name", self.name, ALGORITHMS)
        checks.number("algo.lr", self.lr, strict=True, maximum=limits.LEARNING_RATE)
        for name in ("adam_eps", "clip", "huber_delta", "max_grad_norm"):
            checks.number(
                f"algo.{name}", getattr(self, name), strict=True, maximum=limits.COEFFICIENT
            )
        for name in ("entropy", "value_coef"):
            checks.number(f"algo.{name}", getattr(self, name), maximum=limits.COEFFICIENT)
        for name in ("gamma", "gae_lambda"):
            if checks.number(f"algo.{name}", getattr(self, name)) > 1:
                raise ValueError(f"algo.{name} must be in [0, 1], got {getattr(self, name)!r}")
        checks.integer("algo.epochs", self.epochs, minimum=1, maximum=limits.EPOCHS)
        # at most one minibatch per buffered step, chunks no longer than a rollout
        checks.integer("algo.minibatches", self.minibatches, 1, limits.BUFFER_STEPS)
        checks.integer("algo.chunk", self.chunk, minimum=1, maximum=limits.ROLLOUT)
        for name in ("lr_decay", "value_clip", "value_norm", "advantage_norm"):
            checks.flag(f"algo.{name}", getattr(self, name))

    @property
    def constrained(self) -> bool:
        return self.name == "mappo_lag"


@dataclass(frozen=True)
class PolicyConfig:
    """One Table II method: the observation variant (§V-B) and the algorithm that trains it.

    obs: perception (the past τ grids, no predictor), prediction (the current grid and the h
    forecasts), uncertainty (forecasts and uncertainty maps). uncertainty_fusion: fuse the
    neighbours' forecasts and maps by eq. 10–11 (needs fusion=early or late; with early this
    is CoopUQ); without it the uncertainty map is the ego's own (eq. 9).
    """

    method: str = "coopuq"  # the name Table II prints
    obs: str = "uncertainty"
    uncertainty_fusion: bool = True
    uncertainty_input: str = "channels"  # channels (the paper) | added (the authors' code)
    samples: int = 4  # M forecasts per robot-step (the authors: 8)
    delay: int = 0  # message delay in steps during training (evaluation: 0 and 2)
    # the decoder of the predictor in the loop (None: predictor.decoder, Table I's); the
    # direct one is 5x cheaper per forecast (its own cached predictor, trained when missing)
    decoder: str | None = None
    # how the predictor's backbone runs in the loop (coopuq.rl.runtime): channels_last, eager
    # or compile (inductor: about 1.6x on the demo predictor here, after a ~1 min compile)
    runtime: str = "channels_last"
    # use the repository's shipped policy of this method, fusion, scale and seed instead of
    # training one (coopuq.jobs.shipped; refused with the differences if its config differs)
    shipped: bool = False

    def __post_init__(self):
        checks.plain_name("policy.method", self.method)  # part of the cache path
        checks.integer("policy.samples", self.samples, minimum=1, maximum=limits.SAMPLES)
        checks.integer("policy.delay", self.delay, minimum=0, maximum=limits.EPISODE_STEPS)
        checks.choice("policy.obs", self.obs, OBSERVATIONS)
        if self.decoder is not None:
            checks.choice("policy.decoder", self.decoder, DECODERS)
        checks.flag("policy.uncertainty_fusion", self.uncertainty_fusion)
        checks.flag("policy.shipped", self.shipped)
        if self.uncertainty_fusion and self.obs != "uncertainty":
            raise ValueError(
                f"policy.uncertainty_fusion needs policy.obs=uncertainty, got {self.obs!r}"
            )
        self.observation()  # validates the remaining fields

    def aggregate(self, fusion: str) -> str:
        """How the predictor of cooperation `fusion` fuses forecasts for this observation."""
        if self.uncertainty_fusion:
            if fusion not in ("early", "late"):
                raise ValueError(
                    f"policy {self.method!r} fuses forecasts by uncertainty: it needs "
                    f"fusion=early or fusion=late, got fusion={fusion}"
                )
            return "uncertainty"
        if self.obs == "perception":
            return "none"
        return "max" if fusion == "late" else "none"

    def observation(self) -> ObservationConfig:
        return ObservationConfig(
            obs=self.obs,
            uncertainty_input=self.uncertainty_input,
            samples=self.samples,
            delay=self.delay,
            runtime=self.runtime,
        )

    @property
    def uses_predictor(self) -> bool:
        return self.obs != "perception" and not self.is_baseline

    @property
    def is_baseline(self) -> bool:
        """A planner evaluated as is (job=navigate), with nothing to train."""
        return self.method in BASELINE_METHODS


@dataclass(frozen=True)
class RLConfig:
    """One training run: the world, the environments, the budget, checkpoints and the seed.

    Envs are reset at every checkpoint (every `checkpoint_every` iterations), in the
    uninterrupted run too, so a run resumed from a checkpoint continues as the uninterrupted
    one does; the episodes cut there end as truncated and bootstrap from the value.
    """

    scenario: str = "train"  # conf/scenario/<name>.yaml
    max_steps: int | None = None  # episode length override (world steps; the scenario's: 40 s)
    # the policy acts every k world steps of 0.1 s (coopuq.rl.decisions); rollout, chunk,
    # total_env_steps and gamma count decisions. 1: ours until now; the authors' Unity: 2
    decision_interval: int = 1
    # behaviour cloning of a planner before RL (coopuq.rl.teacher); the paper: none
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    num_envs: int = 8
    workers: int = field(default=0, metadata={"artifact": False})  # env processes (0: inline)
    rollout: int = 128  # steps per environment per iteration
    total_env_steps: int = 100_000  # the budget: environment steps over all environments
    # the budget of a method with the predictor in the loop, whose steps cost several times a
    # perception step (None: total_env_steps); the demo preset sizes each to its wall time
    # (setup_for puts it into total_env_steps, which is what the cache key holds)
    predictor_env_steps: int | None = field(default=None, metadata={"artifact": False})
    checkpoint_every: int = 5  # iterations
    seed: int = 0  # training seed (envs, init, sampling); a multirun over it gives seeds
    max_time_s: float | None = field(default=None, metadata={"artifact": False})
    log: str = field(default="csv", metadata={"artifact": False})
    progress: bool = field(default=True, metadata={"artifact": False})
    plot: bool = field(default=True, metadata={"artifact": False})  # learning_curves.png
    # where the frozen predictor in the loop runs: cpu | cuda | auto (cuda when available);
    # the world, the policy's networks and the update stay on the CPU
    accelerator: str = field(default="cpu", metadata={"artifact": False})
    # after training: SR/CR/TR of the trained and the untrained policy on fresh episodes
    eval_episodes: int = field(default=0, metadata={"artifact": False})
    eval_scenario: str = field(default="test", metadata={"artifact": False})
    eval_seed: int = field(default=10_000, metadata={"artifact": False})  # not a training seed

    def __post_init__(self):
        for name in ("scenario", "eval_scenario"):  # refused now, not after the training
            scenario_path(checks.plain_name(f"rl.{name}", getattr(self, name)))
        check_interval("rl.decision_interval", self.decision_interval)
        checks.integer("rl.num_envs", self.num_envs, minimum=1, maximum=limits.ENVS)
        checks.integer("rl.workers", self.workers, minimum=0, maximum=limits.PROCESSES)
        checks.integer("rl.rollout", self.rollout, minimum=1, maximum=limits.ROLLOUT)
        if self.num_envs * self.rollout > limits.BUFFER_STEPS:
            raise ValueError(
                f"rl.num_envs × rl.rollout must be at most {limits.BUFFER_STEPS:,} steps in the "
                f"rollout buffer (coopuq.limits), got {self.num_envs} × {self.rollout}"
            )
        checks.integer("rl.total_env_steps", self.total_env_steps, minimum=1, maximum=10**12)
        if self.predictor_env_steps is not None:
            checks.integer(
                "rl.predictor_env_steps", self.predictor_env_steps, minimum=1, maximum=10**12
            )
        checks.integer("rl.checkpoint_every", self.checkpoint_every, minimum=1, maximum=10**9)
        checks.integer("rl.seed", self.seed, minimum=0, maximum=limits.SEED)
        if self.max_steps is not None:
            checks.integer("rl.max_steps", self.max_steps, minimum=1, maximum=limits.EPISODE_STEPS)
        if self.max_time_s is not None:
            checks.number("rl.max_time_s", self.max_time_s, strict=True)
        checks.choice("rl.log", self.log, LOGGERS)
        checks.flag("rl.progress", self.progress)
        checks.flag("rl.plot", self.plot)
        checks.choice("rl.accelerator", self.accelerator, ("cpu", "cuda", "auto"))
        checks.integer("rl.eval_episodes", self.eval_episodes, minimum=0, maximum=limits.EPISODES)
        checks.integer("rl.eval_seed", self.eval_seed, minimum=0, maximum=limits.SEED)

    @property
    def iterations(self) -> int:
        per_iteration = self.num_envs * self.rollout
        return max(1, -(-self.total_env_steps // per_iteration))


def predictor_device(accelerator: str) -> torch.device:
    """The device of `rl.accelerator` (cpu | cuda | auto); cuda must be available."""
    cuda = torch.cuda.is_available()
    if accelerator == "cuda" and not cuda:
        raise ValueError(
            "rl.accelerator=cuda, but this PyTorch sees no CUDA device "
            f"(torch {torch.__version__}; a CPU build?): use rl.accelerator=cpu or auto"
        )
    return torch.device("cuda" if accelerator != "cpu" and cuda else "cpu")
