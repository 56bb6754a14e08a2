"""MAPPO and MAPPO-Lagrangian (eq. 15): the whole rollout-and-update loop, top to bottom.

One iteration: every robot of E environments acts for `rl.rollout` steps (one batched,
frozen predictor forward and one batched policy forward per step, coopuq.rl.observations),
rewards (eq. 13–14) come from the env and costs (eq. 12) from the fused forecast and
uncertainty each robot sees after its action; GAE per robot (truncation bootstraps, termination
does not); then `algo.epochs` passes over recurrent chunks of `algo.chunk` steps in
`algo.minibatches` minibatches, PPO's clipped surrogate on the reward advantage (MAPPO) or on
(A_r − λ·A_c)/(1 + λ) (MAPPO-Lagrangian), clipped Huber value losses, and finally one update
of λ from the rollout's mean per-step cost against ε (`algo.lagrange.cost_limit`).

Checkpoints (coopuq.rl.checkpoint) are written every `rl.checkpoint_every` iterations, where
the environments are also reset (in every run, so a resumed run continues as the
uninterrupted one; the episodes cut there end as truncated and bootstrap from the value).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.policy import Actor, Critic, PolicyNetConfig
from coopuq.perception.config import WindowConfig
from coopuq.rl.buffer import RolloutBuffer
from coopuq.rl.checkpoint import load_training_state, save_policy, save_training_state
from coopuq.rl.config import AlgoConfig, RLConfig
from coopuq.rl.cost import CostConfig, prediction_cost
from coopuq.rl.decisions import DecisionStepper, decision_env
from coopuq.rl.lagrange import make_lagrangian
from coopuq.rl.losses import (
    approx_kl,
    clip_fraction,
    clipped_surrogate,
    lagrangian_advantage,
    masked_mean,
    value_loss,
)
from coopuq.rl.normalizer import ValueNormalizer
from coopuq.rl.observations import ObservationConfig, PolicyObservations
from coopuq.rl.progress import EpisodeTracker, ProgressLog, plot_learning_curves
from coopuq.rl.returns import gae, normalize_advantages
from coopuq.rl.teacher import warm_start
from coopuq.rl.vector_env import VectorEnv
from coopuq.sim.scenarios import EnvConfig

NET_INPUTS = ("maps", "ego", "neighbors", "neighbor_mask")


class TrainingDiverged(ValueError):
    """A loss became NaN or infinite (a ValueError, so the CLI reports it in one line)."""


@dataclass(frozen=True)
class PolicySetup:
    """Everything one training run is made of, as typed objects (built by coopuq.jobs)."""

    env: EnvConfig
    window: WindowConfig  # the predictor's windows (fusion mode, τ, h, K, radius)
    observation: ObservationConfig
    net: PolicyNetConfig  # map_frames and map_channels set for the observation
    algo: AlgoConfig
    cost: CostConfig
    rl: RLConfig
    fusion: str  # the predictor's cooperation (none for perception without cooperation)
    aggregate: str  # its forecast fusion: none, max or uncertainty


def flat(obs: dict, keys=NET_INPUTS) -> dict[str, Tensor]:
    """(E, R, ...) tensors → (E·R, ...) float tensors."""
    return {k: torch.as_tensor(obs[k], dtype=torch.float32).flatten(0, 1) for k in keys}


def step_costs(obs: dict, observed: np.ndarray, cfg: CostConfig, resolution: float) -> np.ndarray:
    """Eq. 12 for every robot that is observed after the step, 0 for the others: (E·R,)."""
    if "pred" not in obs:
        return np.zeros(observed.size)
    pred, unc = (np.asarray(obs[k], np.float32) for k in ("pred", "unc"))
    cost = prediction_cost(
        pred.reshape(-1, *pred.shape[2:]), unc.reshape(-1, *unc.shape[2:]), cfg, resolution
    )
    return np.where(observed.reshape(-1), cost, 0.0)


def check_finite(iteration: int, **losses: Tensor) -> None:
    for name, value in losses.items():
        if not torch.isfinite(value):
            raise TrainingDiverged(
                f"iteration {iteration + 1}: the {name.replace('_', ' ')} is {value.item()}; "
                "training stopped "
                "(try a lower algo.lr or algo.max_grad_norm)"
            )


def training_state(actor, critic, opts, norms, lagrangian, iteration: int) -> dict:
    return {
        "iteration": torch.tensor(iteration),
        "actor": actor.state_dict(),
        "critic": critic.state_dict(),
        "actor_optim": opts[0].state_dict(),
        "critic_optim": opts[1].state_dict(),
        "value_norm": norms[0].state_dict(),
        "cost_value_norm": norms[1].state_dict(),
        "lagrangian": lagrangian.state_dict(),
        "torch_rng": torch.get_rng_state(),
    }


def segment_seed(seed: int, iteration: int) -> int:
    """The env seed of the checkpoint segment starting at `iteration`."""
    return int(np.random.SeedSequence([seed, iteration]).generate_state(1)[0])


def ppo_update(
    actor, critic, opts, buffer, algo: AlgoConfig, lam: float, iteration: int, actor_too=True
):
    """algo.epochs passes of minibatched recurrent-chunk updates; returns mean statistics.

    With a shared map encoder (`net.share_encoder`) it runs once per minibatch and the sum of
    both losses trains it. actor_too=False steps the critics only (their warm-up on a
    warm-started policy's rollouts: the actor and a shared encoder stay as they are)."""
    stats = defaultdict(list)
    shared = critic.shares_maps
    for _ in range(algo.epochs):
        for mb in buffer.minibatches(algo.chunk, algo.minibatches):
            valid = mb.valid.float()
            features = None
            if shared:
                features = actor.trunk.map_features(mb.obs, lead=2)
                if not actor_too:
                    features = features.detach()
            log_probs, entropy = actor.evaluate(
                mb.obs, mb.actor_hidden, mb.starts, mb.actions, features
            )
            advantage = mb.advantages
            if algo.constrained:
                advantage = lagrangian_advantage(mb.advantages, mb.cost_advantages, lam)
            policy_loss = clipped_surrogate(log_probs, mb.log_probs, advantage, algo.clip, valid)
            entropy_mean = masked_mean(entropy, valid)
            actor_loss = policy_loss - algo.entropy * entropy_mean
            values, _ = critic.values_sequence(mb.obs, mb.critic_hidden, mb.starts, features)
            clip = algo.clip if algo.value_clip else math.inf
            v_loss = value_loss(
                values["reward"], mb.values, mb.returns, clip, algo.huber_delta, valid
            )
            c_loss = torch.zeros(())
            if algo.constrained:
                c_loss = value_loss(
                    values["cost"], mb.cost_values, mb.cost_returns, clip, algo.huber_delta, valid
                )
            critic_loss = algo.value_coef * (v_loss + c_loss)
            check_finite(iteration, policy_loss=actor_loss, value_loss=critic_loss)
            pairs = ((opts[0], actor_loss, actor), (opts[1], critic_loss, critic))
            if not actor_too:
                pairs = pairs[1:]
            if shared:  # one backward: the encoder's gradient is the sum of both losses'
                for opt, _, _ in pairs:
                    opt.zero_grad(set_to_none=True)
                sum(loss for _, loss, _ in pairs).backward()
            for opt, loss, net in pairs:
                if not shared:
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                params = net.own_parameters() if net is critic else list(net.parameters())
                nn.utils.clip_grad_norm_(params, algo.max_grad_norm)
                opt.step()
            with torch.no_grad():
                stats["policy_loss"].append(policy_loss.item())
                stats["value_loss"].append(v_loss.item())
                stats["cost_value_loss"].append(c_loss.item())
                stats["entropy"].append(entropy_mean.item())
                stats["kl"].append(approx_kl(log_probs, mb.log_probs, valid))
                stats["clip_fraction"].append(
                    clip_fraction(log_probs, mb.log_probs, algo.clip, valid)
                )
    return {k: float(np.mean(v)) for k, v in stats.items()}


def make_networks(net: PolicyNetConfig) -> tuple[Actor, Critic]:
    """The actor and the reward + cost critic (sharing the actor's map encoder when
    `net.share_encoder`)."""
    actor = Actor(net)
    shared = actor.trunk.maps if net.share_encoder else None
    return actor, Critic(net, ("reward", "cost"), shared_maps=shared)


def collect_step(actor, critic, x: dict, h_actor, h_critic, starts):
    """One batched actor and critic forward while collecting (no gradients)."""
    with torch.no_grad():
        features = actor.trunk.map_features(x, lead=1) if critic.shares_maps else None
        action, log_prob, next_h_actor = actor.act(x, h_actor, starts, map_features=features)
        values, next_h_critic = critic.values(x, h_critic, starts, features)
    return action, log_prob, values, next_h_actor, next_h_critic


def compute_targets(buffer, last_values, last_cost_values, norms, algo: AlgoConfig) -> None:
    """GAE and returns for reward and cost; normalised value targets stored in the buffer.

    The cost advantage is only centred, as OmniSafe does: its scale against the reward
    advantage is λ's to set."""
    valid = buffer.valid.numpy()
    for prefix, raw, last, norm in (
        ("", buffer.values, last_values, norms[0]),
        ("cost_", buffer.cost_values, last_cost_values, norms[1]),
    ):
        signal = (buffer.costs if prefix else buffer.rewards).numpy()
        values = norm.denormalize(raw) if algo.value_norm else raw
        last = norm.denormalize(last) if algo.value_norm else last
        adv, ret = gae(
            signal,
            values.numpy(),
            buffer.next_values(values, last).numpy(),
            buffer.terminated.numpy(),
            buffer.truncated.numpy(),
            valid,
            algo.gamma,
            algo.gae_lambda,
        )
        if algo.value_norm:
            norm.update(ret, valid)
            ret = norm.normalize(ret)
        if algo.advantage_norm and not prefix:
            adv = normalize_advantages(adv, valid)
        elif algo.advantage_norm:
            adv = np.where(valid, adv - adv[valid].mean(), 0.0) if valid.any() else adv
        setattr(buffer, f"{prefix}advantages", torch.as_tensor(adv, dtype=torch.float32))
        setattr(buffer, f"{prefix}returns", torch.as_tensor(ret, dtype=torch.float32))


def train_policy(
    setup: PolicySetup,
    out_dir: Path,
    predictor: CooperativePredictor | None = None,
    trained_as: dict | None = None,
    config_key: dict | None = None,
    stop_after: int | None = None,
) -> dict:
    """Train (or resume) the policy of `setup` in `out_dir`; returns the final summary.

    predictor: the frozen predictor for the prediction and uncertainty observations.
    config_key: the run's defining config (a resumed checkpoint must match it).
    stop_after: stop after this many iterations in total (tests: a run cut short).
    """
    rl, algo, e_n, r_n = setup.rl, setup.algo, setup.rl.num_envs, setup.env.num_robots
    out, ckpt_dir = Path(out_dir), Path(out_dir) / "checkpoints"
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(rl.seed)
    k = rl.decision_interval
    env = decision_env(setup.env, k)
    actor, critic = make_networks(setup.net)
    opts = (
        torch.optim.Adam(actor.parameters(), lr=algo.lr, eps=algo.adam_eps),
        torch.optim.Adam(critic.own_parameters(), lr=algo.lr, eps=algo.adam_eps),
    )
    norms = (ValueNormalizer(), ValueNormalizer())
    # ε is per world step (0.1 s); a decision of k world steps costs k times as much (Δt = k·dt)
    lagrange = dataclasses.replace(algo.lagrange, cost_limit=algo.lagrange.cost_limit * k)
    lagrangian = make_lagrangian(lagrange)
    key = config_key if config_key is not None else {}
    start, resumed = 0, load_training_state(ckpt_dir, key)
    if resumed is not None:
        start, state = resumed
        actor.load_state_dict(state["actor"])
        critic.load_state_dict(state["critic"])
        opts[0].load_state_dict(state["actor_optim"])
        opts[1].load_state_dict(state["critic_optim"])
        norms[0].load_state_dict(state["value_norm"])
        norms[1].load_state_dict(state["cost_value_norm"])
        lagrangian.load_state_dict(state["lagrangian"])
        torch.set_rng_state(state["torch_rng"])
        print(f"resuming from iteration {start} ({ckpt_dir})")
    log = ProgressLog(out, resume_after=start if resumed is not None else None)
    wandb_run = _wandb(rl, out, key)
    iterations = rl.iterations if stop_after is None else min(stop_after, rl.iterations)
    tracker = EpisodeTracker(e_n, r_n)
    venv = observer = None
    t_start, agent_steps_done = time.perf_counter(), 0
    timings = defaultdict(float)  # seconds per phase, for benchmarks/bench_rl.py
    if resumed is None and rl.teacher.name != "none":  # behaviour cloning, then RL
        warm = warm_start(actor, setup, env, predictor, out, timings)
        torch.save(actor.state_dict(), out / "warm_start.pt")
        state = training_state(actor, critic, opts, norms, lagrangian, 0)
        save_training_state(ckpt_dir, 0, state, key)
        print(f"warm start: {warm['summary']}")
    critic_only = rl.teacher.critic_iterations if rl.teacher.name != "none" else 0
    bar = _progress_bar(rl, start, iterations)
    try:
        for it in range(start, iterations):
            t_iter = time.perf_counter()
            if it == start or it % rl.checkpoint_every == 0:  # a segment starts: fresh envs
                if venv is not None:
                    venv.close()
                    timings["predictor"] += observer.timings.get("predictor", 0.0)
                venv = VectorEnv(env, e_n, seed=segment_seed(rl.seed, it), workers=rl.workers)
                batch = venv.reset()
                observer = PolicyObservations(
                    setup.observation, env, e_n, setup.fusion, predictor,
                    seed=segment_seed(rl.seed, it), decision_interval=k,
                )  # fmt: skip
                observer.push(batch)
                stepper = DecisionStepper(venv, k, _timed(observer.push, timings))
                obs = observer.build()
                h_actor = torch.zeros(e_n * r_n, setup.net.gru_hidden)
                h_critic = torch.zeros(e_n * r_n, setup.net.gru_hidden)
                tracker.reset_running()
            lr = algo.lr * (1.0 - it / rl.iterations) if algo.lr_decay else algo.lr
            for opt in opts:
                for group in opt.param_groups:
                    group["lr"] = lr
            x = actor.trunk.pool_maps(flat(obs))
            buffer = RolloutBuffer(
                rl.rollout, e_n * r_n, {k: tuple(v.shape[1:]) for k, v in x.items()},
                setup.net.gru_hidden, setup.net.gru_hidden,
            )  # fmt: skip
            acted_steps = 0
            for t in range(rl.rollout):
                x = actor.trunk.pool_maps(flat(obs))  # stored pooled: the epochs replay them
                valid = torch.as_tensor(batch.active.reshape(-1))
                starts = torch.as_tensor(batch.episode_start.reshape(-1))
                tick = time.perf_counter()
                action, log_prob, values, next_h_actor, next_h_critic = collect_step(
                    actor, critic, x, h_actor, h_critic, starts
                )
                timings["policy"] += time.perf_counter() - tick
                buffer.add_observation(
                    t, x, actions=action, log_probs=log_prob, values=values["reward"],
                    cost_values=values["cost"], valid=valid, starts=starts,
                    actor_hidden=h_actor, critic_hidden=h_critic,
                )  # fmt: skip
                h_actor, h_critic = next_h_actor, next_h_critic
                acted = batch.active
                tick = time.perf_counter()
                pushed = timings["observation"]
                batch = stepper.step(action.reshape(e_n, r_n, -1).numpy(), batch)
                tock = time.perf_counter()
                timings["simulation"] += tock - tick - (timings["observation"] - pushed)
                obs = observer.build()
                tick = time.perf_counter()
                timings["observation"] += tick - tock
                costs = step_costs(obs, batch.observed, setup.cost, setup.window.resolution)
                timings["cost"] += time.perf_counter() - tick
                acted_flat = acted.reshape(-1)
                buffer.add_outcome(
                    t,
                    np.where(acted_flat, batch.rewards.reshape(-1), 0.0),
                    np.where(acted_flat, costs, 0.0),
                    acted_flat & batch.terminated.reshape(-1),
                    acted_flat & batch.truncated.reshape(-1),
                )
                tracker.record(
                    batch.rewards, acted, batch.terminated, batch.truncated, batch.events
                )
                acted_steps += int(acted.sum())
            tick = time.perf_counter()
            with torch.no_grad():
                last, _ = critic.values(
                    flat(obs), h_critic, torch.as_tensor(batch.episode_start.reshape(-1))
                )
            compute_targets(buffer, last["reward"], last["cost"], norms, algo)
            mean_cost = float(masked_mean(buffer.costs, buffer.valid.float()))
            lam = lagrangian.value if algo.constrained else 0.0
            stats = ppo_update(
                actor, critic, opts, buffer, algo, lam, it, actor_too=it >= critic_only
            )
            if algo.constrained:
                lagrangian.update(mean_cost)
            timings["update"] += time.perf_counter() - tick
            agent_steps_done += acted_steps
            elapsed = time.perf_counter() - t_iter
            row = {
                "iteration": it + 1,
                "env_steps": (it + 1) * e_n * rl.rollout,
                "agent_steps": acted_steps,
                **tracker.summary(),
                "cost": mean_cost if predictor is not None or algo.constrained else math.nan,
                "lambda": lagrangian.value if algo.constrained else math.nan,
                "cost_limit": lagrange.cost_limit if algo.constrained else math.nan,
                "lr": lr,
                **stats,
                "agent_steps_per_s": acted_steps / elapsed,
                "robot_s_per_s": acted_steps * k * setup.env.dt / elapsed,
                "wall_s": time.perf_counter() - t_start,
            }
            log.append(row)
            if wandb_run is not None:
                wandb_run.log({k: v for k, v in row.items() if v == v}, step=row["env_steps"])
            if bar is not None:
                bar.update(1)
                bar.set_postfix(SR=_fmt(row["sr"]), cost=_fmt(row["cost"]), lam=_fmt(lam))
            done = it + 1 == iterations
            timed_out = rl.max_time_s is not None and time.perf_counter() - t_start > rl.max_time_s
            if (it + 1) % rl.checkpoint_every == 0 or done or timed_out:
                state = training_state(actor, critic, opts, norms, lagrangian, it + 1)
                save_training_state(ckpt_dir, it + 1, state, key)
            if timed_out and not done:
                print(f"warning: rl.max_time_s={rl.max_time_s} fired after iteration {it + 1}")
                break
    finally:
        if venv is not None:
            venv.close()
        if bar is not None:
            bar.close()
        if wandb_run is not None:
            wandb_run.finish()
    save_policy(out / "policy.pt", actor, trained_as or {})
    rows = log.rows()
    if rl.plot:
        title = _title(setup, (config_key or {}).get("method"))
        plot_learning_curves(rows, out / "learning_curves.png", title)
    if observer is not None:  # the observation's split: grids vs the predictor's forward
        timings["predictor"] += observer.timings.get("predictor", 0.0)
    return {
        "iterations": len(rows),
        "rows": rows,
        "agent_steps": agent_steps_done,
        "wall_s": time.perf_counter() - t_start,
        "timings": dict(timings),
    }


def _timed(push, timings: dict):
    """push, its seconds added to timings["observation"] (the window buffer's share)."""

    def timed(batch, envs):
        tick = time.perf_counter()
        push(batch, envs)
        timings["observation"] += time.perf_counter() - tick

    return timed


def _fmt(value) -> str:
    return (
        "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.2f}"
    )


def _title(setup: PolicySetup, method: str | None = None) -> str:
    """The curves' title in the paper's names (Table II's method and cooperation)."""
    from coopuq.report.paper import TABLE2_NAMES

    name, cooperation = TABLE2_NAMES.get((method, setup.fusion), (method, setup.fusion))
    if name is None:  # no method named (a benchmark, a test): the observation
        name = f"{setup.observation.obs} observation"
    algo = "MAPPO-Lagrangian" if setup.algo.constrained else "MAPPO"
    cooperation = "no cooperation" if cooperation in ("No", "none") else f"{cooperation} fusion"
    k = setup.rl.decision_interval
    teacher = "" if setup.rl.teacher.name == "none" else f", warm start: {setup.rl.teacher.name}"
    return (
        f"{name}, {cooperation} ({algo}): decisions every {k * setup.env.dt:.1f} s"
        f"{teacher} (seed {setup.rl.seed})"
    )


def _wandb(rl: RLConfig, out: Path, config: dict):
    """An offline W&B run in out/wandb when rl.log=wandb (`wandb sync` uploads it later)."""
    if rl.log != "wandb":
        return None
    try:
        import wandb
    except ImportError:
        raise ValueError(
            "rl.log=wandb needs the wandb package: pip install coopuq[wandb]"
        ) from None
    return wandb.init(mode="offline", dir=str(out), config=config, resume="allow")


def _progress_bar(rl: RLConfig, start: int, total: int):
    if not rl.progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=start, unit="it", desc="policy", dynamic_ncols=True)
