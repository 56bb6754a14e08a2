"""The 2-D multi-robot social-navigation simulator (a stand-in for the paper's Unity3D world)."""

from coopuq.sim.env import CoopNavEnv, parallel_env
from coopuq.sim.scenarios import EnvConfig, load_scenario
from coopuq.sim.scene import Scene, load_scene, scene_from_dict

__all__ = [
    "CoopNavEnv",
    "EnvConfig",
    "Scene",
    "load_scenario",
    "load_scene",
    "parallel_env",
    "scene_from_dict",
]
