"""A warm start for the policy: behaviour cloning of a planner, with DAgger relabelling.

Crowd-navigation RL commonly starts from imitation of a planner (CrowdNav pre-trains on ORCA
episodes), and a privileged teacher is how sensor-only students are trained in robotics (Ross,
Gordon and Bagnell, "A reduction of imitation learning and structured prediction to no-regret
online learning", AISTATS 2011: DAgger). Here the teacher is the privileged ORCA robot
(`coopuq.baselines.orca`, the pedestrians' true states) or NavMesh; the student is the policy
itself, on its own observations (maps, forecasts and uncertainty as its method sees them).

`warm_start` runs `teacher.rounds` rounds. In each, E environments run `teacher.rollout`
decisions; at every decision the teacher's action for every running robot is computed from the
world (the label), and who drives is DAgger's mixture: in round i each robot's decision is the
teacher's with probability β_i = `teacher.mix`^i (round 0: the teacher alone) and the student's
otherwise (its mean action plus Gaussian noise of σ = `teacher.action_std`), so the rows are
more and more the student's own states, relabelled by the teacher. Every round's rows are kept
(DAgger's aggregate), and after each round the actor is fitted to them for `teacher.epochs`
passes of recurrent chunks (the PPO update's chunks, `algo.chunk` long, replayed from the
stored hidden states): the mean action's squared error to the label, averaged over valid rows.
The actor's σ is then set to `teacher.action_std`, so that RL starts by exploring around the
cloned behaviour. The critics and λ then start from the warm-started policy's rollouts: the
trainer's first `teacher.critic_iterations` iterations update only them.

The teacher reads the worlds of the envs, so it needs them in this process (`rl.workers=0`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from coopuq import checks, limits
from coopuq.rl.buffer import RolloutBuffer
from coopuq.rl.decisions import DecisionStepper
from coopuq.rl.losses import masked_mean
from coopuq.rl.observations import PolicyObservations
from coopuq.rl.progress import EpisodeTracker
from coopuq.rl.vector_env import VectorEnv

TEACHERS = ("none", "orca", "navmesh")


@dataclass(frozen=True)
class TeacherConfig:
    """The warm start (`rl.teacher`); name=none (the paper: RL from scratch) turns it off."""

    name: str = "none"  # none | orca (privileged) | navmesh
    rounds: int = 4  # DAgger rounds; the teacher drives round 0, the student the rest
    rollout: int = 100  # decisions per env and round
    epochs: int = 8  # passes over every round's rows after each round
    minibatches: int = 4
    lr: float = 1e-3
    action_std: float = 0.25  # m/s: the student's noise while it drives, and σ after
    mix: float = 0.5  # round i: the teacher takes each robot's decision with probability mix^i
    critic_iterations: int = 2  # RL iterations that train only the critics, from the warm start

    def __post_init__(self):
        checks.choice("rl.teacher.name", self.name, TEACHERS)
        maxima = {"rounds": limits.HISTORY, "rollout": limits.ROLLOUT}
        maxima |= {"epochs": limits.EPOCHS, "minibatches": limits.BUFFER_STEPS}
        for name, maximum in maxima.items():
            checks.integer(f"rl.teacher.{name}", getattr(self, name), minimum=1, maximum=maximum)
        most = limits.HISTORY
        checks.integer("rl.teacher.critic_iterations", self.critic_iterations, 0, most)
        checks.number("rl.teacher.lr", self.lr, strict=True, maximum=limits.LEARNING_RATE)
        if checks.number("rl.teacher.mix", self.mix) > 1:
            raise ValueError(f"rl.teacher.mix must be in [0, 1], got {self.mix}")
        if checks.number("rl.teacher.action_std", self.action_std, strict=True) > 2.0:
            raise ValueError(f"rl.teacher.action_std must be at most 2 m/s, got {self.action_std}")


def make_teacher(name: str):
    if name == "orca":
        from coopuq.baselines.orca import OrcaPolicy

        return OrcaPolicy()
    from coopuq.baselines.navmesh import NavMeshPolicy

    return NavMeshPolicy(rng=np.random.default_rng(0))


class Teachers:
    """One teacher per env, reset with each episode: labels (E, R, 2) robot-frame actions of
    the running robots (zero elsewhere)."""

    def __init__(self, venv: VectorEnv, name: str):
        self.venv, self.name = venv, name
        self.teachers = [make_teacher(name) for _ in range(venv.num_envs)]

    def labels(self, batch) -> np.ndarray:
        e_n, r_n = batch.active.shape
        out = np.zeros((e_n, r_n, 2), np.float32)
        for e, teacher in enumerate(self.teachers):
            if not batch.active[e].any():
                continue
            env = self.venv.local_env(e)
            if batch.episode_start[e, 0]:
                teacher.reset(env)
            for agent, action in teacher(env).items():
                out[e, env.possible_agents.index(agent)] = action
        return out


def bc_loss(actor, mb) -> torch.Tensor:
    """Masked mean squared error of the mean action to the teacher's, over valid rows."""
    mean = actor.mean_sequence(mb.obs, mb.actor_hidden, mb.starts)
    return masked_mean((mean - mb.actions).square().sum(-1), mb.valid.float())


def collect_round(actor, setup, env, predictor, round_index: int, tracker, timings):
    """One round's rows: the student's observations and hidden states, the teacher's labels."""
    from coopuq.rl.train import flat, segment_seed

    rl, cfg = setup.rl, setup.rl.teacher
    e_n, r_n, k = rl.num_envs, env.num_robots, rl.decision_interval
    seed = segment_seed(rl.seed + 1_000_003, round_index)  # apart from RL's segments
    generator = torch.Generator().manual_seed(seed)
    std = torch.full((2,), float(cfg.action_std))
    buffer = None
    with VectorEnv(env, e_n, seed=seed, workers=0) as venv:
        batch = venv.reset()
        observer = PolicyObservations(
            setup.observation, env, e_n, setup.fusion, predictor, seed=seed, decision_interval=k
        )
        observer.push(batch)
        stepper = DecisionStepper(venv, k, observer.push)
        teachers = Teachers(venv, cfg.name)
        hidden = torch.zeros(e_n * r_n, setup.net.gru_hidden)
        tracker.reset_running()
        for t in range(cfg.rollout):
            tick = time.perf_counter()
            x = actor.trunk.pool_maps(flat(observer.build()))
            timings["observation"] += time.perf_counter() - tick
            if buffer is None:
                shapes = {key: tuple(v.shape[1:]) for key, v in x.items()}
                buffer = RolloutBuffer(cfg.rollout, e_n * r_n, shapes, hidden.shape[1], 1)
            tick = time.perf_counter()
            labels = teachers.labels(batch)
            timings["teacher"] += time.perf_counter() - tick
            starts = torch.as_tensor(batch.episode_start.reshape(-1))
            tick = time.perf_counter()
            with torch.no_grad():
                mean, _, next_hidden = actor.act(x, hidden, starts, deterministic=True)
            timings["policy"] += time.perf_counter() - tick
            valid = torch.as_tensor(batch.active.reshape(-1))
            buffer.add_observation(
                t, x, actions=torch.from_numpy(labels.reshape(-1, 2)), valid=valid,
                starts=starts, actor_hidden=hidden,
            )  # fmt: skip
            beta = cfg.mix**round_index
            noise = torch.randn(mean.shape, generator=generator) * std
            teacher_drives = torch.rand(mean.shape[0], generator=generator) < beta
            action = torch.where(
                teacher_drives[:, None], torch.from_numpy(labels.reshape(-1, 2)), mean + noise
            ).numpy()
            hidden = next_hidden
            acted = batch.active
            tick = time.perf_counter()
            batch = stepper.step(action.reshape(e_n, r_n, 2), batch)
            timings["simulation"] += time.perf_counter() - tick
            tracker.record(batch.rewards, acted, batch.terminated, batch.truncated, batch.events)
    zeros = torch.zeros(buffer.valid.shape)
    buffer.advantages = buffer.cost_advantages = buffer.returns = buffer.cost_returns = zeros
    return buffer


def warm_start(actor, setup, env, predictor, out: Path, timings: dict) -> dict:
    """Behaviour cloning with DAgger (module docstring) of `actor` in place; writes
    warm_start.csv (one row per round) into `out` and returns its rows and a summary line."""
    rl, cfg, algo = setup.rl, setup.rl.teacher, setup.algo
    if rl.workers:
        raise ValueError(
            f"rl.teacher.name={cfg.name} reads the worlds of the envs: it needs rl.workers=0, "
            f"got {rl.workers}"
        )
    if cfg.rollout % algo.chunk:
        raise ValueError(
            f"rl.teacher.rollout ({cfg.rollout}) must be a multiple of algo.chunk ({algo.chunk})"
        )
    opt = torch.optim.Adam(actor.parameters(), lr=cfg.lr)
    tracker = EpisodeTracker(rl.num_envs, env.num_robots)
    buffers, rows, t0 = [], [], time.perf_counter()
    for r in range(cfg.rounds):
        buffers.append(collect_round(actor, setup, env, predictor, r, tracker, timings))
        drove = tracker.summary()
        tick = time.perf_counter()
        losses = []
        for _ in range(cfg.epochs):
            for buffer in buffers:
                for mb in buffer.minibatches(algo.chunk, cfg.minibatches):
                    loss = bc_loss(actor, mb)
                    if not torch.isfinite(loss):
                        raise ValueError(f"warm start round {r + 1}: the loss is {loss.item()}")
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(actor.parameters(), algo.max_grad_norm)
                    opt.step()
                    losses.append(loss.item())
        timings["warm_start_update"] += time.perf_counter() - tick
        rows.append(
            {
                "round": r + 1,
                "teacher_share": cfg.mix**r,
                "sr": drove.get("sr"),
                "episodes": drove.get("episodes"),
                "bc_loss": float(np.mean(losses[-max(1, len(losses) // cfg.epochs) :])),
                "wall_s": time.perf_counter() - t0,
            }
        )
        print(
            f"warm start round {r + 1}/{cfg.rounds} (the teacher drove {cfg.mix**r:.0%} of the "
            f"decisions, SR {_fmt(rows[-1]['sr'])}): imitation loss {rows[-1]['bc_loss']:.4f}"
        )
    with torch.no_grad():
        actor.log_std.fill_(math.log(cfg.action_std))
    _write_csv(out / "warm_start.csv", rows)
    last = rows[-1]
    summary = (
        f"{cfg.rounds} rounds of {cfg.name} in {last['wall_s']:.0f} s, imitation loss "
        f"{last['bc_loss']:.4f}, SR in the last round {_fmt(last['sr'])}"
    )
    return {"rows": rows, "summary": summary}


def _fmt(value) -> str:
    return "-" if value is None or value != value else f"{value:.2f}"


def _write_csv(path: Path, rows: list[dict]) -> None:
    from coopuq.io import write_text_atomic

    keys = list(rows[0])
    lines = [",".join(keys)] + [",".join(_cell(row[k]) for k in keys) for row in rows]
    write_text_atomic(path, "\n".join(lines) + "\n")


def _cell(value) -> str:
    if value is None:
        return ""
    return f"{value:.6g}" if isinstance(value, float) else str(value)
