"""Shipped policies: trained Table II policies that come with the repository (issue 18 §4).

    coopuq job=ship fusion=early policy=coopuq     # train (or reuse) and ship one policy
    coopuq job=navigate fusion=early policy=coopuq policy.shipped=true   # evaluate it

Learning a demo policy takes 20-35 minutes on two cores, so `make demo` cannot train all of
Table II's learned rows in its hour; as CrowdNav++ ships `trained_models/`, coopuq ships the
policies `job=ship` writes under `coopuq/shipped/<scale>-<method>-<fusion>-seed<seed>/`:

    manifest.json       the command that trains it, its policy cache key and that key's config,
                        what it was trained as, the commit that shipped it, the training's wall
                        time (progress.csv's last wall_s), the machine, the files' sha256
    policy.pt/.json     the actor's weights (weights-only) and what it was trained as
    predictor/          the frozen predictor in its loop (model.pt/.json), when it has one
    progress.csv, learning_curves.png, warm_start.csv   its training record

`policy.shipped=true` loads one instead of training: the live config must give the same
policy key config as the manifest's (else a one-line error with the differences), every file
must match its checksum, and weights are read weights-only and checked for keys, shapes and
finiteness. The shipped predictor replaces the locally trained one in the policy's loop (its
config is part of the key config); Table I still trains and evaluates its own.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import shutil
import subprocess
import time
from pathlib import Path
from typing import TYPE_CHECKING

from coopuq import checks
from coopuq.io import file_sha256, read_json, write_json_atomic
from coopuq.models.checkpoint import CheckpointError

if TYPE_CHECKING:
    from coopuq.jobs.config import RunConfig
    from coopuq.jobs.policy import TrainedPolicy

SHIPPED = Path(__file__).resolve().parents[1] / "shipped"
MANIFEST = "manifest.json"
RECORD = ("progress.csv", "learning_curves.png", "warm_start.csv")
PREDICTOR_FILES = ("model.pt", "model.json")


def shipped_name(cfg: RunConfig) -> str:
    """`<scale>-<method>-<fusion>-seed<seed>`: one shipped policy per Table II row and seed."""
    return f"{cfg.scale}-{cfg.policy.method}-{cfg.fusion.mode}-seed{cfg.rl.seed}"


def command_for(cfg: RunConfig) -> list[str]:
    """The overrides of the one `coopuq job=policy` command that trains `cfg`'s policy: the
    method, the fusion mode and, where they are not the defaults, the scale and the seed."""
    out = ["job=policy", f"fusion={cfg.fusion.mode}", f"policy={cfg.policy.method}"]
    if cfg.scale != "demo":
        out.append(f"scale={cfg.scale}")
    if cfg.rl.seed != 0:
        out.append(f"rl.seed={cfg.rl.seed}")
    return out


def policy_key_config(cfg: RunConfig) -> tuple[dict, str, str | None]:
    """(the policy's cache key config as JSON data, its key, its predictor's key) of `cfg`,
    computed without building anything."""
    from coopuq.jobs.policy import loop_predictor_config, policy_recipe, setup_for
    from coopuq.jobs.predict import predictor_key

    setup = setup_for(cfg)
    key = None
    if cfg.policy.uses_predictor:
        key = predictor_key(loop_predictor_config(cfg, setup.fusion))
    recipe = policy_recipe(setup, cfg.policy, key, build=None)
    return json.loads(json.dumps(checks.json_ready(recipe.config))), recipe.key, key


def differences(saved, wanted) -> list[str]:
    """`key: shipped X, config Y` for every leaf where two JSON configs differ."""
    from coopuq.models.checkpoint import _differences

    if not isinstance(saved, dict):
        return [f"the manifest's recipe: shipped {saved!r}"]
    return _differences(saved, wanted, saved_as="shipped")


def read_manifest(directory: Path) -> dict:
    """The manifest of the shipped policy in `directory`, its files checked against their
    sha256; a one-line ValueError naming what is missing or changed."""
    if not directory.is_dir():
        known = ", ".join(available(directory.parent)) or "none"
        raise ValueError(
            f"policy.shipped=true: no shipped policy {directory.name} in {directory.parent} "
            f"(shipped: {known}); train it with policy.shipped=false"
        )
    manifest = read_json(directory / MANIFEST, what="a shipped policy's manifest")
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        raise ValueError(f"{directory / MANIFEST}: not a shipped policy manifest")
    for rel, digest in manifest["files"].items():
        path = directory / rel
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise ValueError(f"{directory / MANIFEST}: file {rel!r} is outside the policy")
        if not path.is_file() or path.is_symlink():
            raise ValueError(f"{path}: missing from the shipped policy (or not a regular file)")
        if file_sha256(path) != digest:
            raise ValueError(f"{path}: checksum differs from {MANIFEST}'s: the file changed")
    return manifest


def available(root: Path = SHIPPED) -> list[str]:
    """The names of the shipped policies under `root`."""
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if (p / MANIFEST).is_file())


def mismatch(cfg: RunConfig, root: Path = SHIPPED) -> str | None:
    """None when `load(cfg)` would find a shipped policy with `cfg`'s config; else why not."""
    directory = root / shipped_name(cfg)
    if not (directory / MANIFEST).is_file():
        return "no shipped policy"
    try:
        manifest = read_manifest(directory)
    except ValueError as err:
        return str(err)
    diff = differences(manifest.get("recipe"), policy_key_config(cfg)[0])
    return f"the shipped policy differs ({'; '.join(diff[:3])})" if diff else None


def load(cfg: RunConfig, root: Path = SHIPPED) -> TrainedPolicy:
    """The shipped policy of `cfg` ready to act (see the module docstring)."""
    from coopuq.jobs.policy import TrainedPolicy, freeze_predictor, setup_for, trained_as_for

    directory = root / shipped_name(cfg)
    manifest = read_manifest(directory)
    config, _, predictor_key = policy_key_config(cfg)
    diff = differences(manifest.get("recipe"), config)
    if diff:
        shown = "; ".join(diff[:4]) + (f"; and {len(diff) - 4} more" if len(diff) > 4 else "")
        raise ValueError(
            f"policy.shipped=true: {directory.name} was trained with another config ({shown}); "
            "train it with policy.shipped=false"
        )
    setup = setup_for(cfg)
    predictor = None
    if cfg.policy.uses_predictor:
        try:
            predictor = freeze_predictor(directory / "predictor" / "model.pt", cfg, setup)
        except CheckpointError as err:
            raise ValueError(str(err)) from None
    trained_as = trained_as_for(setup, predictor_key)
    return TrainedPolicy(setup, predictor, predictor_key, directory, trained_as, {})


def _commit() -> str:
    """The checkout's commit (with `+dirty` when it has uncommitted changes), or `unknown`."""
    repo = SHIPPED.parent.parent
    try:
        head = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if head.returncode != 0:
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def _wall_s(policy_dir: Path) -> float | None:
    """The training's wall time: the last row of progress.csv (its `wall_s` column)."""
    from coopuq.rl.progress import read_rows

    rows = read_rows(policy_dir / "progress.csv") if (policy_dir / "progress.csv").is_file() else []
    return float(rows[-1]["wall_s"]) if rows and rows[-1].get("wall_s") else None


def ship(cfg: RunConfig, root: Path = SHIPPED) -> Path:
    """Train (or reuse) `cfg`'s policy and write it under `root` as a shipped policy; refused
    when `cfg` is not what its one-line command (`command_for`) composes to."""
    from coopuq.jobs.config import compose
    from coopuq.jobs.policy import prepare

    overrides = command_for(cfg)
    config, key, predictor_key = policy_key_config(cfg)
    plain, _, _ = policy_key_config(compose([*overrides, f"out_dir={cfg.out_dir}"]))
    diff = differences(plain, config)
    if diff:
        raise ValueError(
            f"job=ship ships only what `coopuq {' '.join(overrides)}` trains; this config "
            f"differs ({'; '.join(diff[:3])})"
        )
    t0 = time.perf_counter()
    trained = prepare(
        dataclasses.replace(cfg, policy=dataclasses.replace(cfg.policy, shipped=False))
    )
    name = shipped_name(cfg)
    root.mkdir(parents=True, exist_ok=True)
    tmp = root / f".{name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        files = _copy_files(trained, tmp)
        manifest = {
            "name": name,
            "command": "coopuq " + " ".join(overrides),
            "overrides": overrides,
            "policy_key": key,
            "recipe": config,
            "predictor_key": predictor_key,
            "trained_as": json.loads(json.dumps(checks.json_ready(trained.trained_as))),
            "commit": _commit(),
            "wall_s": _wall_s(trained.directory),
            "shipped_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            # the machine that shipped it (the training's own speed is progress.csv's)
            "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
            "files": files,
        }
        write_json_atomic(tmp / MANIFEST, manifest, owner="ship")
        final = root / name
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(f"shipped  {final} ({time.perf_counter() - t0:.0f} s)\ncommand  {manifest['command']}")
    return final


def _copy_files(trained: TrainedPolicy, dest: Path) -> dict[str, str]:
    """Copy the policy, its record and its predictor into `dest`: {relative path: sha256}."""
    src = trained.directory
    names = ["policy.pt", "policy.json", *[n for n in RECORD if (src / n).is_file()]]
    pairs = [(src / n, n) for n in names]
    if trained.predictor_key is not None:
        from coopuq.pipeline.artifacts import ArtifactStore

        predictor_dir = ArtifactStore(src.parent).root / trained.predictor_key
        (dest / "predictor").mkdir()
        pairs += [(predictor_dir / n, f"predictor/{n}") for n in PREDICTOR_FILES]
    files = {}
    for path, rel in pairs:
        shutil.copyfile(path, dest / rel)
        files[rel] = file_sha256(dest / rel)
    return files


def run(cfg: RunConfig) -> dict:
    """job=ship: `ship(cfg)` and its summary."""
    path = ship(cfg)
    manifest = read_manifest(path)
    return {"job": "ship", "shipped": str(path), "command": manifest["command"]}
