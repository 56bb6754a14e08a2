"""`python -m coopuq.run`: the Hydra entry point. Hydra stays here; the jobs take typed objects.

The composed config is typed (coopuq.jobs.config.RunConfig); `job=NAME` picks the job from
coopuq.jobs.registry. An unknown option, a value of the wrong type or one a config dataclass
refuses is one line on stderr, `coopuq: error: ...`, and exit status 2, before anything runs;
Ctrl-C is one line and status 130. The command line is checked first against a cached index
of the options (coopuq.jobs.precheck), so a mistyped key is refused in about a second rather
than after the seconds that importing torch, Lightning and the simulator take.
"""

from __future__ import annotations

import os
import sys

import hydra
from omegaconf import DictConfig

from coopuq.jobs.precheck import GROUP_CHOICE
from coopuq.paths import config_dir

HELP = ("--help", "-h")  # lists the jobs and the config groups, and composes no values


def register_configs(argv: list[str]) -> None:
    """The schema in Hydra's ConfigStore; for `--help`, only the names of its entries
    (coopuq.jobs.groups), which spares help the seconds that importing torch takes."""
    if any(arg in HELP for arg in argv):
        from coopuq.jobs.groups import register_names

        register_names()
    else:
        from coopuq.jobs.config import register

        register()


def precheck(argv: list[str]) -> None:
    """Refuse what the command line alone shows is wrong, before the heavy imports."""
    if any(arg in HELP for arg in argv):
        return
    from coopuq.jobs import option_index
    from coopuq.jobs.precheck import check

    check(argv, option_index.load())


FULL_ERROR = "HYDRA_FULL_ERROR"  # Hydra raises instead of printing its own report


def known_choices(group: str) -> list[str]:
    """The options of config group `group`: its YAML files and its ConfigStore entries."""
    from hydra.core.config_store import ConfigStore

    names = {p.stem for p in (config_dir() / group).glob("*.yaml")}
    try:
        names |= {n.removesuffix(".yaml") for n in ConfigStore.instance().list(group)}
    except OSError:  # not a ConfigStore group
        pass
    return sorted(names)


def check_group_choices(choices: dict) -> None:
    """Config group choices are plain names: `scenario=../../x` would load a YAML file from
    anywhere, since Hydra resolves a choice as a path under the config directory."""
    for group, choice in choices.items():
        if choice is not None and not GROUP_CHOICE.fullmatch(str(choice)):
            known = known_choices(group.split("@")[0])
            hint = f"; choose one of {known}" if known else ""
            raise ValueError(f"{group}={choice!r} is not a config name{hint}")


def run_job(cfg: DictConfig):
    from coopuq.jobs.config import to_run_config
    from coopuq.jobs.registry import run_job as run_registered

    return run_registered(to_run_config(cfg))


def _interrupted() -> None:
    print("coopuq: interrupted", file=sys.stderr)
    sys.exit(130)


def _refuse(message: str) -> None:
    print(f"coopuq: error: {message}", file=sys.stderr)
    sys.exit(2)


def _last_override(*keys: str) -> str | None:
    """The value the command line gives the last of `keys` (Hydra's own run-directory options,
    which a failure while Hydra writes them cannot name)."""
    values = [a.split("=", 1)[1] for a in sys.argv[1:] if a.split("=", 1)[0] in keys]
    return values[-1] if values else None


def _os_error_line(err: OSError, cfg: DictConfig) -> str:
    """`path: reason`; an error that names no file (a library writing on a full disk) names
    the directories this run writes to instead."""
    from coopuq.io import os_error_line

    if err.filename is not None:
        return os_error_line(err)
    reason = err.strerror or " ".join(str(err).split()) or type(err).__name__
    try:
        out = cfg.out_dir
    except Exception:  # noqa: BLE001 - the interpolation needs Hydra's runtime config
        out = "(hydra.run.dir)"
    return f"{reason} while writing under cache_dir={cfg.get('cache_dir')} or out_dir={out}"


@hydra.main(config_path=str(config_dir()), config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> dict | None:
    from hydra.core.hydra_config import HydraConfig

    try:
        check_group_choices(dict(HydraConfig.get().runtime.choices))
        return run_job(cfg)
    except ValueError as err:
        _refuse(" ".join(str(err).split()))
    except OSError as err:  # a full disk, a read-only one, a path inside a file
        _refuse(_os_error_line(err, cfg))
    except KeyboardInterrupt:
        _interrupted()


def main() -> dict | None:
    """The console script. A config that does not compose is refused in one line (Hydra
    reports it in several, with advice about stack traces, and exits with 1); Ctrl-C while
    Hydra composes the config is one line too. With HYDRA_FULL_ERROR=1 set by the user,
    Hydra's traceback is shown instead."""
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from coopuq.typed_config import one_line

    previous = os.environ.get(FULL_ERROR)
    wants_traceback = previous == "1"
    os.environ[FULL_ERROR] = "1"
    try:
        precheck(sys.argv[1:])
        register_configs(sys.argv[1:])
        return _hydra_main()
    except (HydraException, OmegaConfBaseException, ValueError) as err:
        if wants_traceback:
            raise
        _refuse(one_line(err))
    except OSError as err:  # Hydra making its run directory: the jobs' own are caught inside
        if wants_traceback:
            raise
        where = err.filename or _last_override("hydra.run.dir", "hydra.sweep.dir") or "its files"
        _refuse(
            f"hydra.run.dir (or hydra.sweep.dir): cannot create or write {where} "
            f"({err.strerror or err}); choose a writable directory with free space"
        )
    except KeyboardInterrupt:
        _interrupted()
    finally:
        if previous is None:
            os.environ.pop(FULL_ERROR, None)
        else:
            os.environ[FULL_ERROR] = previous


if __name__ == "__main__":
    main()
