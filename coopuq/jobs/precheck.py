"""The command line of `coopuq`, checked before the heavy stack is imported.

`check(argv, index)` refuses, as one ValueError line, what can be known wrong from the
overrides alone: a flag or an override Hydra cannot parse, a key the schema has no field for
(with the nearest valid one), a config group option that does not exist, an unknown job, a
value of the wrong type for an int, float or bool option, and a sweep without `-m`. The keys
and types come from coopuq.jobs.option_index (cached plain data), the group options from the
config directory, so this imports neither torch nor the schemas. It refuses only what the full
composition (coopuq.typed_config) would refuse too, with the same wording where there is one;
what it cannot judge (value bounds, `hydra.*`, interpolations) is left to that composition.
"""

from __future__ import annotations

import re

from coopuq.jobs.groups import STORED_GROUPS
from coopuq.paths import config_dir
from coopuq.typed_config import did_you_mean as _hint
from coopuq.typed_config import override_error_line

GROUP_CHOICE = re.compile(r"[A-Za-z0-9_-]+")  # a config group's option is a plain name
SKIP_FLAGS = ("help", "hydra_help", "info", "shell_completion", "experimental_rerun")
TYPE_NAMES = {"int": "an integer", "float": "a float", "bool": "a boolean"}


def parse_command_line(argv: list[str]):
    """Hydra's own argument parser over `argv`: (its namespace, the flags it does not know)."""
    from hydra._internal.utils import get_args_parser

    parser = get_args_parser()

    def refuse(message: str):
        raise ValueError(message)

    parser.error = refuse  # one line of ours instead of argparse's usage block and exit
    args, unknown = parser.parse_known_args(argv)
    flags = sorted(s for action in parser._actions for s in action.option_strings)
    for extra in unknown:
        if extra.startswith("-"):
            name = extra.split("=", 1)[0]
            raise ValueError(f"unknown flag {name}; {_hint(name, flags)}`coopuq --help` lists them")
    return args, [*args.overrides, *unknown]


def group_options(group: str) -> list[str] | None:
    """The options of config group `group` (a directory of YAML files under conf/, or one
    of the groups the schema stores), or None when `group` is not a config group."""
    directory = config_dir() / group
    names = {p.stem for p in directory.glob("*.yaml")} if directory.is_dir() else set()
    names |= set(STORED_GROUPS.get(group, ()))
    return sorted(names) if names or directory.is_dir() else None


def _values(override) -> list:
    """The values an override sets: one, or each of a comma sweep; [] when not listed."""
    from hydra.core.override_parser.types import ChoiceSweep

    value = override.value()
    if isinstance(value, ChoiceSweep):
        return list(value.list)
    return [] if override.is_sweep_override() else [value]


def _check_group(override, group: str, options: list[str]) -> None:
    for value in _values(override):
        if value is None or (isinstance(value, str) and "${" in value):
            continue
        if not GROUP_CHOICE.fullmatch(str(value)):  # Hydra would read it as a path
            raise ValueError(f"{group}={value!r} is not a config name; choose one of {options}")
        if str(value) not in options:
            raise ValueError(
                f"Could not find '{group}/{value}'; {_hint(str(value), options)}"
                f"choose one of: {', '.join(options)}"
            )


def _lookup(tree: dict, key: str):
    """(the node's entry for `key`, "") if the schema has it; else (None, the refusal line).
    A key below an `any` node is anybody's: ({"kind": "any"}, "")."""
    node, parts = tree, key.split(".")
    for depth, part in enumerate(parts):
        if node.get("kind") != "node":
            return {"kind": "any"}, ""
        fields = node["fields"]
        if part not in fields:
            parent = ".".join(parts[:depth])
            hint = _hint(part, fields, prefix=f"{parent}." if parent else "")
            if not hint and depth == 0:
                hint = _elsewhere(tree, part)
            where = f"{parent} takes" if parent else "options are"
            return None, f"unknown option {key}; {hint}{where}: {', '.join(sorted(fields))}"
        node = fields[part]
    return node, ""


def _elsewhere(tree: dict, name: str) -> str:
    """A top-level `lr=...` most likely meant a field of that name one node down."""
    matches = [
        f"{top}.{name}"
        for top, node in tree["fields"].items()
        if node.get("kind") == "node" and name in node["fields"]
    ]
    return f"did you mean {' or '.join(sorted(matches)[:3])}? " if matches else ""


def _check_type(key: str, leaf: dict, value) -> None:
    """Refuse a value OmegaConf's node of that type would refuse (its rules exactly: `'10'`
    is an int, `yes` a bool)."""
    from omegaconf import nodes
    from omegaconf.errors import ValidationError

    kind = leaf.get("kind")
    node = {"int": nodes.IntegerNode, "float": nodes.FloatNode, "bool": nodes.BooleanNode}
    if kind not in node or (isinstance(value, str) and "${" in value):
        return
    try:
        node[kind](value=value, is_optional=bool(leaf.get("optional")))
    except ValidationError:
        raise ValueError(f"{key} must be {TYPE_NAMES[kind]}, got {value!r}") from None


def _check_key(override, index: dict) -> None:
    key = override.key_or_group
    if key == "hydra" or key.startswith(("hydra.", "hydra/")) or override.is_delete():
        return
    options = group_options(key.split("@")[0])
    if options is not None and "." not in key:
        _check_group(override, key, options)
        return
    leaf, refusal = _lookup(index["options"], key)
    if refusal:
        raise ValueError(refusal)
    if key == "job":
        for value in _values(override):
            if value not in index["jobs"]:
                hint = _hint(str(value), index["jobs"])
                raise ValueError(
                    f"unknown job {value!r}; {hint}known jobs: {', '.join(index['jobs'])}"
                )
    for value in _values(override):
        _check_type(key, leaf, value)


def check(argv: list[str], index: dict) -> None:
    """Refuse `argv` (the arguments after `coopuq`) in one ValueError line if it is wrong in a
    way the overrides alone show; return quietly otherwise, and for what this cannot judge."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    args, overrides = parse_command_line(argv)
    if any(getattr(args, flag) for flag in SKIP_FLAGS):
        return
    if args.config_dir or args.config_path or args.config_name not in (None, "config"):
        return  # another primary config or search path: its keys are not this index's
    parser = OverridesParser.create()
    parsed = []
    for text in overrides:
        try:
            parsed.append(parser.parse_override(text))
        except HydraException as err:
            raise ValueError(override_error_line(text, err)) from None
    for override in parsed:
        if override.is_sweep_override() and not args.multirun:
            key = override.key_or_group
            raise ValueError(
                f"{override.input_line} sweeps over several values: add -m to run one job per "
                f"value (a list is {key}=[a,b], a string with a comma {key}='a,b')"
            )
        _check_key(override, index)
