"""Shipped policies (coopuq.jobs.shipped): `job=ship` writes one, `policy.shipped=true` loads it
only when the live config is the one it was trained with, and every policy the repository
ships loads and is what its manifest's command trains."""

from __future__ import annotations

import json

import pytest
import torch

from coopuq.jobs import shipped
from coopuq.jobs.config import compose
from coopuq.rl.checkpoint import load_policy_state


def _cfg(tmp_path, *extra):
    return compose(
        [
            "scale=smoke",
            "fusion=none",
            "policy=perception",
            f"cache_dir={tmp_path / 'cache'}",
            f"out_dir={tmp_path / 'out'}",
            *extra,
        ]
    )


@pytest.fixture(scope="module")
def shipped_perception(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ship")
    cfg = _cfg(tmp)
    path = shipped.ship(cfg, root=tmp / "shipped")
    return tmp, cfg, path


def test_ship_writes_the_policy_its_record_and_a_manifest_of_checksums(shipped_perception):
    tmp, cfg, path = shipped_perception
    assert path == tmp / "shipped" / "smoke-perception-none-seed0"
    manifest = json.loads((path / "manifest.json").read_text())
    assert manifest["command"] == "coopuq job=policy fusion=none policy=perception scale=smoke"
    assert {"policy.pt", "policy.json", "progress.csv"} <= set(manifest["files"])
    assert manifest["wall_s"] > 0 and manifest["predictor_key"] is None
    assert not list((tmp / "shipped").glob(".*partial*"))  # nothing half-written left


def test_a_loaded_shipped_policy_has_the_trained_weights(shipped_perception):
    tmp, cfg, path = shipped_perception
    live = _cfg(tmp, "policy.shipped=true")
    trained = shipped.load(live, root=tmp / "shipped")
    actor = trained.actor(0)
    cache = next(p for p in (tmp / "cache").glob("policy-perception-*") if p.is_dir())
    want = load_policy_state(cache / "policy.pt", trained.trained_as)
    for key, value in actor.state_dict().items():
        assert torch.equal(value, want[key]), key


def test_a_shipped_policy_of_another_config_is_refused_with_the_differences(shipped_perception):
    tmp, _, _ = shipped_perception
    live = _cfg(tmp, "policy.shipped=true", "net.gru_hidden=24")
    with pytest.raises(ValueError, match=r"trained with another config \(.*gru_hidden: shipped"):
        shipped.load(live, root=tmp / "shipped")
    assert "differs" in shipped.mismatch(live, root=tmp / "shipped")


def test_a_changed_file_or_a_missing_policy_is_one_line(shipped_perception, tmp_path):
    tmp, cfg, path = shipped_perception
    copy = tmp_path / "shipped"
    import shutil

    shutil.copytree(path, copy / path.name)
    weights = copy / path.name / "policy.pt"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 1
    weights.write_bytes(bytes(data))
    live = _cfg(tmp, "policy.shipped=true")
    with pytest.raises(ValueError, match=r"policy.pt: checksum differs"):
        shipped.load(live, root=copy)
    with pytest.raises(ValueError, match=r"no shipped policy smoke-perception-none-seed3"):
        shipped.load(_cfg(tmp, "policy.shipped=true", "rl.seed=3"), root=copy)


def test_ship_refuses_a_config_its_one_line_command_does_not_make(tmp_path):
    cfg = _cfg(tmp_path, "rl.total_env_steps=120")
    with pytest.raises(ValueError, match=r"ships only what `coopuq job=policy .*total_env_steps"):
        shipped.ship(cfg, root=tmp_path / "shipped")
    assert not (tmp_path / "shipped").exists() and not (tmp_path / "cache").exists()


@pytest.mark.parametrize("name", shipped.available())
def test_every_shipped_policy_loads_and_is_what_its_command_trains(name):
    manifest = shipped.read_manifest(shipped.SHIPPED / name)  # checksums too
    cfg = compose([*manifest["overrides"], "out_dir=unused", "policy.shipped=true"])
    assert shipped.shipped_name(cfg) == name
    assert manifest["command"] == "coopuq " + " ".join(shipped.command_for(cfg))
    assert shipped.differences(manifest["recipe"], shipped.policy_key_config(cfg)[0]) == []
    trained = shipped.load(cfg)
    trained.actor(cfg.rl.seed)  # weights-only, keys, shapes and finiteness checked
    assert (trained.predictor is None) == (manifest["predictor_key"] is None)


def test_the_repository_ships_the_demo_policies_of_issue_18():
    assert {"demo-perception-none-seed0", "demo-coopuq-early-seed0"} <= set(shipped.available())


@pytest.mark.parametrize("pretrained", [True, False])
def test_make_demo_evaluates_a_shipped_policy_at_its_own_budget(pretrained, capsys):
    from coopuq.jobs.paper import stages

    cfg = compose(
        ["fusion=none", "paper.methods=[perception]", "paper.table1=false",
         f"paper.pretrained={str(pretrained).lower()}", "out_dir=unused"]
    )  # fmt: skip
    ((name, job, sub), _navmesh) = stages(cfg)
    assert (name, job) == ("navigate-perception-seed0", "navigate")
    assert sub.policy.shipped is pretrained
    budget = cfg.rl.total_env_steps if pretrained else cfg.paper.policy_env_steps
    assert sub.rl.total_env_steps == budget
    said = capsys.readouterr().out
    assert ("the shipped policy" in said) is pretrained
