"""Where the Hydra configs live: top-level `conf/` in a checkout, `coopuq/conf` in a wheel."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def config_dir() -> Path:
    """The directory holding `config.yaml` and the config groups."""
    for candidate in (_PACKAGE / "conf", _PACKAGE.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(
        f"coopuq configs not found in {_PACKAGE / 'conf'} or {_PACKAGE.parent / 'conf'}; "
        "reinstall the package"
    )
