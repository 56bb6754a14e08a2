"""What `conf/config.yaml` takes from Hydra's ConfigStore rather than from YAML files: its
schema, and the groups whose options are the config dataclasses themselves (the predictor's
presets are PredictorConfig's classmethods; train and eval have one option, their defaults).

`coopuq --help` lists the groups and their options and nothing else, so it gets entries that
carry only these names (`register_names`): importing the schemas imports torch, seconds that
help does not need. Everything else composes against the schemas (coopuq.jobs.config).
"""

from __future__ import annotations

SCHEMA = "coopuq_config"  # the ConfigStore name config.yaml's defaults list starts with
STORED_GROUPS = {
    "predictor": ("smoke", "demo", "paper"),  # PredictorConfig.smoke(), .demo(), .paper()
    "net": ("smoke", "demo", "paper"),  # PolicyNetConfig.smoke(), .demo(), .paper()
    "train": ("default",),  # TrainConfig()
    "eval": ("default",),  # EvalConfig()
}


def register_names() -> None:
    """Untyped, empty entries under the schema's and the groups' names (for `--help`)."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(name=SCHEMA, node={})
    for group, names in STORED_GROUPS.items():
        for name in names:
            store.store(group=group, name=name, node={})
