"""The rollout of one iteration, (T steps, N = E·R robots), and its recurrent chunks.

Row t of robot n is the transition from observation t: what the robot saw (`obs`), did
(`actions`, `log_probs`), was worth (`values`, `cost_values`: the critics' raw outputs, in the
value normaliser's space), got (`rewards`, `costs`) and how the step ended (`terminated`,
`truncated`). `valid` marks rows where the robot acted (it was in the world and its episode
running); `starts` rows whose observation opened an episode (the GRU starts from zero there);
`actor_hidden` / `critic_hidden` the recurrent states the networks were given at that row, so
that a chunk replays from where collection was.

Maps are kept as float16 (occupancy probabilities and 0/1 grids lose nothing that matters at
this precision, and a demo rollout of 8 × 3 robots × 128 steps × 12 maps of 64 × 64 halves
from 600 to 300 MB).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import Tensor

MAP_KEYS = ("maps",)  # observation keys stored at half precision


@dataclass
class Minibatch:
    """Recurrent chunks: every tensor is (L, n, ...) for n chunks of L steps, hidden (n, H)."""

    obs: dict[str, Tensor]
    actions: Tensor
    log_probs: Tensor
    values: Tensor
    cost_values: Tensor
    advantages: Tensor
    cost_advantages: Tensor
    returns: Tensor
    cost_returns: Tensor
    valid: Tensor
    starts: Tensor
    actor_hidden: Tensor
    critic_hidden: Tensor


class RolloutBuffer:
    def __init__(
        self,
        steps: int,
        agents: int,
        obs_shapes: dict[str, tuple[int, ...]],
        actor_hidden: int,
        critic_hidden: int,
        action_dim: int = 2,
    ):
        t, n = steps, agents
        self.steps, self.agents = t, n
        self.obs = {
            key: torch.zeros((t, n, *shape), dtype=torch.float16 if key in MAP_KEYS else None)
            for key, shape in obs_shapes.items()
        }
        self.actions = torch.zeros((t, n, action_dim))
        self.log_probs, self.values, self.cost_values = (torch.zeros((t, n)) for _ in range(3))
        self.rewards, self.costs = torch.zeros((t, n)), torch.zeros((t, n))
        self.terminated, self.truncated, self.valid, self.starts = (
            torch.zeros((t, n), dtype=torch.bool) for _ in range(4)
        )
        self.actor_hidden = torch.zeros((t, n, actor_hidden))
        self.critic_hidden = torch.zeros((t, n, critic_hidden))
        self.advantages = self.cost_advantages = self.returns = self.cost_returns = None

    def add_observation(self, t: int, obs: dict[str, Tensor], **rows: Tensor) -> None:
        """Row t's observation side: obs (N, ...) per key, and any of actions, log_probs,
        values, cost_values, valid, starts, actor_hidden, critic_hidden."""
        for key, store in self.obs.items():
            store[t] = obs[key]
        for name, value in rows.items():
            getattr(self, name)[t] = value

    def add_outcome(self, t: int, rewards, costs, terminated, truncated) -> None:
        """Row t's outcome, known after the step: each (N,)."""
        self.rewards[t] = torch.as_tensor(rewards, dtype=torch.float32)
        self.costs[t] = torch.as_tensor(costs, dtype=torch.float32)
        self.terminated[t] = torch.as_tensor(terminated)
        self.truncated[t] = torch.as_tensor(truncated)

    def next_values(self, values: Tensor, last: Tensor) -> Tensor:
        """(T, N): the value of the observation after each row, row t + 1's, then `last`."""
        return torch.cat([values[1:], last.reshape(1, -1)])

    def minibatches(
        self, chunk: int, count: int, generator: torch.Generator | None = None
    ) -> Iterator[Minibatch]:
        """The T·N/chunk chunks (each robot's rollout cut every `chunk` steps) in a random
        order, dealt into `count` minibatches (MAPPO's recurrent generator).

        Chunks without a valid row (a robot done and waiting for its env's reset for all
        `chunk` steps) are left out: every loss is a mean over valid rows, so they add
        nothing but the cost of their forward and backward (about a quarter of a demo
        rollout's chunks)."""
        if self.steps % chunk:
            raise ValueError(
                f"rl.rollout ({self.steps}) must be a multiple of algo.chunk ({chunk})"
            )
        if self.advantages is None:
            raise RuntimeError("set advantages and returns before drawing minibatches")
        per_agent = self.steps // chunk
        total = per_agent * self.agents
        order = torch.randperm(total, generator=generator)
        has_valid = self.valid.reshape(per_agent, chunk, self.agents).any(1).flatten()
        order = order[has_valid[order]]
        count = min(count, len(order))
        for part in order.tensor_split(count) if count else ():
            yield self._chunks(part // self.agents, part % self.agents, chunk)

    def _chunks(self, chunk_index: Tensor, agent: Tensor, length: int) -> Minibatch:
        steps = chunk_index.reshape(1, -1) * length + torch.arange(length).reshape(-1, 1)
        agents = agent.reshape(1, -1).expand_as(steps)

        def take(x: Tensor) -> Tensor:
            return x[steps, agents]

        first = chunk_index * length
        return Minibatch(
            obs={key: take(value).float() for key, value in self.obs.items()},
            actions=take(self.actions),
            log_probs=take(self.log_probs),
            values=take(self.values),
            cost_values=take(self.cost_values),
            advantages=take(self.advantages),
            cost_advantages=take(self.cost_advantages),
            returns=take(self.returns),
            cost_returns=take(self.cost_returns),
            valid=take(self.valid),
            starts=take(self.starts),
            actor_hidden=self.actor_hidden[first, agent],
            critic_hidden=self.critic_hidden[first, agent],
        )
