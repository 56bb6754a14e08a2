"""The predictor-augmented observations as a PettingZoo ParallelEnv, for other MARL libraries.

    env = PredictiveObservationEnv(load_scenario("train"), ObservationConfig(obs="uncertainty"),
                                   fusion="early", predictor=frozen_predictor, seed=0)
    obs, infos = env.reset(seed=0)        # obs[agent]: maps, ego, neighbors, neighbor_mask

One `CoopNavEnv` (coopuq.sim.env) underneath; each agent's observation is its row of
`PolicyObservations.build` (coopuq.rl.observations, shared_rl.md) as numpy float32: maps
(T, C, S, S), ego (4,), neighbors (K, 8), neighbor_mask (K,). Actions, rewards, terminations,
truncations and infos are the env's own, passed through (BenchMARL and TorchRL wrap a
ParallelEnv as it is). A robot that terminated this step has left the world: its final
observation is zero, as in the vector env's batch; a truncated robot's is its real last one.
"""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from coopuq.models.cooperative import CooperativePredictor
from coopuq.rl.observations import ObservationConfig, PolicyObservations
from coopuq.rl.step_batch import NEIGHBOR_FEATURES, BlockRecorder
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.scenarios import EnvConfig

__all__ = ["PredictiveObservationEnv"]


class PredictiveObservationEnv(ParallelEnv):
    """A ParallelEnv whose observations are the policy's (module docstring)."""

    metadata = {"name": "coopuq_nav_predictive_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        env_config: EnvConfig,
        obs_config: ObservationConfig | None = None,
        fusion: str = "none",
        predictor: CooperativePredictor | None = None,
        seed: int | None = None,
    ):
        obs_config = ObservationConfig() if obs_config is None else obs_config
        self.env = CoopNavEnv(env_config, seed=seed)
        self.config, self.obs_config = env_config, obs_config
        self.observations = PolicyObservations(
            obs_config, env_config, 1, fusion, predictor, seed=0 if seed is None else seed
        )
        self.possible_agents = list(self.env.possible_agents)
        self.agents: list[str] = []
        self._recorder = BlockRecorder(1, env_config.num_robots, env_config.num_beams)

    @functools.cache  # noqa: B019 - one env, a handful of agents
    def observation_space(self, agent: str) -> spaces.Dict:
        cfg, window = self.obs_config, self.observations.window
        t_len, c_len = cfg.map_shape(window.past, window.future)
        top = 2.0 if cfg.obs == "uncertainty" and cfg.uncertainty_input == "added" else 1.0
        k, inf = self.config.max_neighbors, np.float32(np.inf)
        return spaces.Dict(
            {
                "maps": spaces.Box(0.0, top, (t_len, c_len, window.size, window.size), np.float32),
                "ego": spaces.Box(-inf, inf, (4,), np.float32),
                "neighbors": spaces.Box(-inf, inf, (k, NEIGHBOR_FEATURES), np.float32),
                "neighbor_mask": spaces.Box(0.0, 1.0, (k,), np.float32),
            }
        )

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Box:
        return self.env.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None):
        _, infos = self.env.reset(seed=seed, options=options)
        self._recorder.record_reset(0, self.env.world)
        self.agents = list(self.env.agents)
        return self._observe(self.agents), infos

    def step(self, actions: dict):
        stepped = list(self.env.agents)
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self._recorder.record_step(0, self.env, rewards, terms, truncs, infos)
        self.agents = list(self.env.agents)
        return self._observe(list(obs)) if stepped else {}, rewards, terms, truncs, infos

    def _observe(self, agents: list[str]) -> dict:
        """The policy's observation of `agents`, each a dict of numpy arrays."""
        batch = self._recorder.batch(self.config.comm_radius, self.config.max_neighbors)
        self.observations.push(batch)
        built = self.observations.build(numpy=True)
        keys = ("maps", "ego", "neighbors", "neighbor_mask")
        index = {a: i for i, a in enumerate(self.possible_agents)}
        return {a: {key: built[key][0, index[a]] for key in keys} for a in agents}

    def close(self) -> None:
        self.env.close()
