"""The typed config of every `coopuq` command: one dataclass per concern, checked as it composes.

`RunConfig` is the schema of `conf/config.yaml`, registered in Hydra's ConfigStore (as
BenchMARL does) with the core's own config dataclasses as its nodes: a YAML value or a
command-line override that names no field, or has the wrong type, fails while Hydra composes;
`to_run_config` then builds the dataclasses (`OmegaConf.to_object`), whose `__post_init__`
checks the values. A field added to one of those dataclasses is an option at once, with its
default, and nothing else to write.

Groups (`conf/<group>/` or the ConfigStore): `scenario` (EnvConfig), `dataset` (DatasetConfig;
its world comes from a scenario too), `predictor` (PredictorConfig's presets), `train`
(TrainConfig), `eval` (EvalConfig), `fusion` (FusionConfig); `scale` presets set them;
`window` (WindowConfig) and `episodes` (job=episodes) are plain nodes.

Where OmegaConf and the dataclasses disagree: a frozen dataclass makes OmegaConf mark its node
read-only, so the schema's nodes are made writable before they are stored (`_writable`); a
`tuple` field arrives as a list, which the dataclass turns back into a tuple in `__post_init__`
(`checks.tuples_from_lists`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, fields, is_dataclass

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException

from coopuq import checks
from coopuq.data.build import DatasetConfig
from coopuq.data.windows import WindowConfig
from coopuq.jobs.episodes import EpisodesConfig
from coopuq.jobs.predict import FusionConfig
from coopuq.lit.evaluate import EvalConfig
from coopuq.lit.train import TrainConfig
from coopuq.models.sogmp import PredictorConfig
from coopuq.sim.scenarios import EnvConfig

SCHEMA = "coopuq_config"  # the ConfigStore name config.yaml's defaults list starts with
PREDICTOR_PRESETS = ("smoke", "demo", "paper")  # PredictorConfig's classmethods


@dataclass(frozen=True)
class RunConfig:
    """Everything a job may read; each job reads the nodes it needs (coopuq.jobs.registry)."""

    job: str = "predict"  # coopuq.jobs.registry.JOBS
    scale: str = "demo"  # the preset picked with scale=NAME (conf/scale/NAME.yaml sets it)
    seed: int = 0
    threads: int = 2  # torch threads (2 is fastest on a 2-core machine)
    workers: int = 2  # dataset build processes
    cache_dir: str = "runs/cache"  # datasets and checkpoints, keyed by their recipe
    out_dir: str = "runs/out"  # config.yaml: Hydra's run directory
    scenario: EnvConfig = field(default_factory=EnvConfig)  # the world of job=episodes
    dataset: DatasetConfig = field(default_factory=lambda: DatasetConfig(env=EnvConfig()))
    window: WindowConfig = field(default_factory=WindowConfig)  # the predictor's grids
    predictor: PredictorConfig = field(default_factory=PredictorConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)
    episodes: EpisodesConfig = field(default_factory=EpisodesConfig)  # job=episodes

    def __post_init__(self):
        from coopuq.jobs.registry import job_named

        job_named(self.job)
        checks.integer("seed", self.seed, minimum=0)
        checks.integer("threads", self.threads, minimum=1)
        checks.integer("workers", self.workers, minimum=1)


def _writable(node: DictConfig) -> DictConfig:
    """`node` with the read-only flag that frozen dataclasses set cleared, at every level:
    Hydra merges the YAML files and the overrides into it."""
    OmegaConf.set_readonly(node, None)
    for key in node.keys():
        if isinstance(node[key], DictConfig):
            _writable(node[key])
    return node


def register() -> None:
    """Store the schema and the groups that have no YAML files in Hydra's ConfigStore
    (idempotent). The predictor presets are PredictorConfig's classmethods, not copies."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(name=SCHEMA, node=_writable(OmegaConf.structured(RunConfig)))
    for name in PREDICTOR_PRESETS:
        preset = getattr(PredictorConfig, name)()
        store.store(group="predictor", name=name, node=_writable(OmegaConf.structured(preset)))
    for group, schema in (("train", TrainConfig), ("eval", EvalConfig)):
        store.store(group=group, name="default", node=_writable(OmegaConf.structured(schema)))


def _node_error(cfg: DictConfig, path: str, err: ValueError) -> ValueError:
    """The innermost node under `cfg` whose dataclass refuses its values, and its complaint
    with the option named as a user writes it (`dataset.env.num_pedestrians must be ...`)."""
    for key in cfg.keys():
        child = cfg._get_node(key)
        if isinstance(child, DictConfig) and OmegaConf.get_type(child) not in (dict, None):
            try:
                OmegaConf.to_object(child)
            except ValueError as inner:
                return _node_error(child, f"{path}{key}.", inner)
    return ValueError(_qualified(str(err), path, cfg))


_INTERPOLATION = re.compile(r"\$\{([\w.]+)\}")


def _qualified(message: str, path: str, cfg: DictConfig) -> str:
    """`message` naming its field by its full path: the dataclasses name a field by itself
    (`size must be ...`) or by the node they usually sit at (`render.format ...`). A field
    that only copies another option (`dataset.seed: ${seed}`) is named by that option."""
    if not path:
        return message
    first, _, rest = message.partition(" ")
    first = first.rstrip(":,")
    node = path.rstrip(".")
    last = node.rsplit(".", 1)[-1]
    schema = OmegaConf.get_type(cfg)
    names = {f.name for f in fields(schema)} if is_dataclass(schema) else set()
    name = first.split(".")[0]
    if name in names and first == name and OmegaConf.is_interpolation(cfg, name):
        source = _INTERPOLATION.fullmatch(str(OmegaConf.to_container(cfg)[name]))
        if source:
            return f"{source.group(1)} {rest}"
    if first.startswith((path, node + "=")):
        return message
    if name in names:
        return path + message
    if first.startswith((last + ".", last + "=")):
        return node[: len(node) - len(last)] + message
    return f"{node}: {message}"


def _unknown_option(cfg: DictConfig, path: str = "") -> str | None:
    """The first key under `cfg` that its dataclass has no field for (`+train.bogus=1` adds
    one past the schema), as a one-line complaint; None if there is none."""
    schema = OmegaConf.get_type(cfg)
    if not is_dataclass(schema):
        return None
    names = {f.name for f in fields(schema)}
    for key in cfg.keys():
        if key not in names:
            where = f"{path.rstrip('.')} takes" if path else "options are"
            return f"unknown option {path}{key}; {where}: {', '.join(sorted(names))}"
        child = cfg._get_node(key)
        if isinstance(child, DictConfig) and (found := _unknown_option(child, f"{path}{key}.")):
            return found
    return None


def compose(overrides: list[str]) -> RunConfig:
    """The typed config of `coopuq OVERRIDES`, composed without running anything (Hydra's
    compose API; `out_dir`, Hydra's run directory under `coopuq`, must be among the overrides).
    Anything that does not compose or validate is a ValueError of one line."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException

    from coopuq.paths import config_dir

    register()
    try:
        with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
            cfg = hydra_compose(config_name="config", overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        raise ValueError(one_line(err)) from err
    return to_run_config(cfg)


def to_run_config(cfg: DictConfig) -> RunConfig:
    """The composed config as typed objects; a value a dataclass refuses is a ValueError
    naming the option (`train.lr must be a finite number > 0, got 0.0`)."""
    unknown = _unknown_option(cfg)
    if unknown:
        raise ValueError(unknown)
    try:
        return OmegaConf.to_object(cfg)
    except ValueError as err:
        raise _node_error(cfg, "", err) from None


SUBKEY_HINTS = {
    "scale": " (scale=NAME picks a preset; the sizes it sets are options of their own nodes: "
    "train.max_steps, eval.windows, dataset.steps, predictor=NAME, ...)",
}
_CONVERSION = re.compile(r"Value '(.*)' of type '\w+' could not be converted to (\w+)")


def _omegaconf_line(err) -> str:
    """An OmegaConf complaint (unknown key, wrong type, ...) naming the option's full key."""
    key = err.full_key or ""
    message = str(err.msg).strip().splitlines()[0] if err.msg else type(err).__name__
    if isinstance(err, (ConfigKeyError, ConfigAttributeError)) and "not in" in message:
        parent = key.rpartition(".")[0]
        schema = err.object_type
        valid = sorted(f.name for f in fields(schema)) if is_dataclass(schema) else []
        where = f"{parent} takes" if parent else "options are"
        return f"unknown option {key}" + (f"; {where}: {', '.join(valid)}" if valid else "")
    if message.startswith("Cannot convert 'dict'"):
        hint = SUBKEY_HINTS.get(key, "")
        return f"{key} is one value with no options below it{hint}"
    conversion = _CONVERSION.fullmatch(message)
    if conversion:
        value, kind = conversion.groups()
        article = "an" if kind[0].lower() in "aeiou" else "a"
        return f"{key} must be {article} {kind.lower()}, got {value!r}"
    return f"{key}: {message}" if key else message


def one_line(err: BaseException) -> str:
    """A config that does not compose (a Hydra or OmegaConf error), as one line naming the
    option or the config group."""
    from hydra.errors import MissingConfigException

    cause = err.__cause__
    if isinstance(err, OmegaConfBaseException):
        return _omegaconf_line(err)
    if isinstance(cause, OmegaConfBaseException):
        return _omegaconf_line(cause)
    text = str(err).strip()
    if isinstance(err, MissingConfigException) and err.options:
        first = text.splitlines()[0].removeprefix("In 'config': ")
        return f"{first}; choose one of: {', '.join(sorted(err.options))}"
    return " ".join(text.split())
