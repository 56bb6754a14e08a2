"""A Table II method by name, as its config file defines it, for jobs that run several.

`conf/policy/<name>.yaml` is the one definition of a method: its `policy` node and the `algo`
it overrides. The paper job (coopuq.jobs.paper) runs several methods in one process, so it
reads those files as plain data (yaml.safe_load: no tags, nothing that runs code) and applies
them over the run's own `policy` and `algo` nodes, so the scale's settings (policy.samples,
algo.epochs, ...) and the user's overrides carry over, as they would with `policy=<name>`.
"""

from __future__ import annotations

import dataclasses

import yaml

from coopuq.paths import config_dir
from coopuq.rl.config import AlgoConfig, PolicyConfig

METHOD_FIELDS = ("method", "obs", "uncertainty_fusion")  # what a method file decides


def method_names() -> list[str]:
    return sorted(p.stem for p in (config_dir() / "policy").glob("*.yaml"))


def _algo_override(defaults) -> str | None:
    for entry in defaults or []:
        if isinstance(entry, dict):
            for key, value in entry.items():
                if str(key).replace(" ", "") in ("override/algo", "/algo"):
                    return str(value)
    return None


def method_config(
    name: str, policy: PolicyConfig, algo: AlgoConfig
) -> tuple[PolicyConfig, AlgoConfig]:
    """`policy` and `algo` with method `name`'s choices (conf/policy/<name>.yaml) applied."""
    known = method_names()
    if name not in known:
        raise ValueError(f"unknown method {name!r}; known: {known}")
    path = config_dir() / "policy" / f"{name}.yaml"
    data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    fields = {k: v for k, v in (data.get("policy") or {}).items() if k in METHOD_FIELDS}
    if fields.get("method") != name:
        raise ValueError(f"{path}: policy.method must be {name!r}, got {fields.get('method')!r}")
    algo_name = _algo_override(data.get("defaults"))
    new_algo = algo if algo_name is None else dataclasses.replace(algo, name=algo_name)
    return dataclasses.replace(policy, **fields), new_algo
