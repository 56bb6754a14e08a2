"""Typed Hydra configs: a dataclass schema in the ConfigStore, composed, checked, one line.

A command's schema is a dataclass whose nodes are the project's config dataclasses
(coopuq.jobs.config.RunConfig for `coopuq`, coopuq.data.build_config.BuildConfig for
`coopuq-dataset build`). Hydra refuses, while it composes, a key the schema has no field for
and a value of the wrong type; `to_typed` then builds the dataclasses (`OmegaConf.to_object`),
whose `__post_init__` checks the values. Every refusal becomes one line that names the option
by its full key (`one_line`, `to_typed`).

Where OmegaConf and the dataclasses disagree: a frozen dataclass makes OmegaConf mark its node
read-only, so a schema's nodes are made writable before they are stored (`writable`); a
`tuple` field arrives as a list, which the dataclass turns back into a tuple in `__post_init__`
(`checks.tuples_from_lists`). This module imports neither torch nor the schemas.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import fields, is_dataclass

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import ConfigAttributeError, ConfigKeyError, OmegaConfBaseException


def writable(node: DictConfig) -> DictConfig:
    """`node` with the read-only flag that frozen dataclasses set cleared, at every level:
    Hydra merges the YAML files and the overrides into it."""
    OmegaConf.set_readonly(node, None)
    for key in node.keys():
        if isinstance(node[key], DictConfig):
            writable(node[key])
    return node


def store(name: str, schema_or_preset, group: str | None = None) -> None:
    """Put a dataclass (or an instance: a preset) in Hydra's ConfigStore, writable."""
    from hydra.core.config_store import ConfigStore

    node = writable(OmegaConf.structured(schema_or_preset))
    ConfigStore.instance().store(name=name, node=node, group=group)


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


def did_you_mean(word: str, candidates, prefix: str = "") -> str:
    """`did you mean X? ` for the candidate nearest to a mistyped `word` (difflib), or ''."""
    found = difflib.get_close_matches(str(word), [str(c) for c in candidates], n=1, cutoff=0.6)
    return f"did you mean {prefix}{found[0]}? " if found else ""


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
            hint = did_you_mean(key, names, path)
            return f"unknown option {path}{key}; {hint}{where}: {', '.join(sorted(names))}"
        child = cfg._get_node(key)
        if isinstance(child, DictConfig) and (found := _unknown_option(child, f"{path}{key}.")):
            return found
    return None


def compose(config_name: str, overrides: list[str]):
    """The typed config of the primary config `config_name` (conf/NAME.yaml) with
    `overrides`, composed without running anything (Hydra's compose API; its schema must be
    stored already). Anything that does not compose or validate is a one-line ValueError."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException

    from coopuq.paths import config_dir

    try:
        if (
            GlobalHydra.instance().is_initialized()
        ):  # inside a running app (job=ship): its search path
            cfg = hydra_compose(config_name=config_name, overrides=list(overrides))
        else:
            with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
                cfg = hydra_compose(config_name=config_name, overrides=list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        raise ValueError(one_line(err)) from err
    return to_typed(cfg)


def to_typed(cfg: DictConfig):
    """The composed config as its schema's dataclasses; a value a dataclass refuses is a
    ValueError naming the option (`train.lr must be a finite number > 0, got 0.0`)."""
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
        hint = did_you_mean(key.rpartition(".")[2], valid, f"{parent}." if parent else "")
        return f"unknown option {key}" + (f"; {hint}{where}: {', '.join(valid)}" if valid else "")
    if message.startswith("Cannot convert 'dict'"):
        hint = SUBKEY_HINTS.get(key, "")
        return f"{key} is one value with no options below it{hint}"
    conversion = _CONVERSION.fullmatch(message)
    if conversion:
        value, kind = conversion.groups()
        article = "an" if kind[0].lower() in "aeiou" else "a"
        return f"{key} must be {article} {kind.lower()}, got {value!r}"
    return f"{key}: {message}" if key else message


def override_error_line(text: str, err: BaseException) -> str:
    """An override Hydra's grammar cannot parse, as one line that says how to write it
    (Hydra's own report is the parser's token list and a link)."""
    if "=" not in text and not text.startswith("~"):
        key = text.lstrip("+")
        return f"'{text}' is not an override: write {text}=VALUE (or ~{key} to delete the key)"
    if text.rstrip().endswith(","):
        return (
            f"'{text}' ends with a comma: a sweep lists its values as KEY=A,B (with -m), "
            "with a value after every comma"
        )
    if ",," in text:
        return f"'{text}' has two commas in a row: a sweep lists its values as KEY=A,B (with -m)"
    reason = str(getattr(err, "message", err)).split("See https://")[0]
    reason = " ".join(reason.replace(f"Error parsing override '{text}'", "").split())
    return (
        f"cannot parse override '{text}' ({reason}); write KEY=VALUE, and quote a value with "
        "spaces, brackets or commas: KEY='a, b'"
    )


def one_line(err: BaseException) -> str:
    """A config that does not compose (a Hydra or OmegaConf error), as one line naming the
    option or the config group."""
    from hydra.errors import MissingConfigException, OverrideParseException

    if isinstance(err, OverrideParseException):
        return override_error_line(err.override, err)
    cause = err.__cause__
    if isinstance(err, OmegaConfBaseException):
        return _omegaconf_line(err)
    if isinstance(cause, OmegaConfBaseException):
        return _omegaconf_line(cause)
    text = str(err).strip()
    if isinstance(err, MissingConfigException) and err.options:
        first = text.splitlines()[0].removeprefix("In 'config': ")
        missing = re.search(r"Could not find '[^']*?([^/']+)'", first)
        hint = did_you_mean(missing.group(1), err.options) if missing else ""
        return f"{first}; {hint}choose one of: {', '.join(sorted(err.options))}"
    return " ".join(text.split())
