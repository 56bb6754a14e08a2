"""Artifacts, checkpoints, NaN handling, and a smoke sweep end to end (slow; `tests/test_cli.py`
runs a shorter one in the default suite; Table I's layout: `tests/test_table1.py`)."""

import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import torch

from coopuq.data.build import DatasetConfig, build_dataset
from coopuq.data.collect import CollectConfig
from coopuq.data.windows import WindowConfig, WindowDataset
from coopuq.lit import train as lit_train
from coopuq.lit.module import NonFiniteLossError
from coopuq.lit.train import TrainConfig, train_predictor
from coopuq.models.checkpoint import CheckpointMismatchError, load_predictor
from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.pipeline.artifacts import ArtifactStore, artifact_key
from coopuq.sim.scenarios import load_scenario


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Tiny models train several times faster on one thread on a shared machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_artifacts_are_built_once_even_when_asked_concurrently(tmp_path):
    store = ArtifactStore(tmp_path)
    key = artifact_key("thing", {"a": 1})
    assert key == artifact_key("thing", {"a": 1}) != artifact_key("thing", {"a": 2})
    builds = []

    def build(d: Path):
        builds.append(1)
        (d / "x").write_text("done")

    threads = [
        threading.Thread(target=store.get_or_build, args=(key, {"a": 1}, build)) for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert builds == [1] and (store.path(key) / "x").read_text() == "done"


def test_an_interrupted_build_is_redone(tmp_path):
    store = ArtifactStore(tmp_path)

    def boom(d: Path):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        store.get_or_build("k", {}, boom)
    assert not store.is_done("k")
    store.get_or_build("k", {}, lambda d: (d / "ok").write_text("1"))
    assert store.is_done("k")


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("pipe") / "ds"
    env = load_scenario("train", num_pedestrians=[10, 10], max_steps=10**9)
    cfg = DatasetConfig(
        env=env,
        collect=CollectConfig(),
        episodes={"train": 1, "val": 1, "test": 1},
        steps=20,
        episodes_per_shard=1,
        seed=1,
    )
    build_dataset(cfg, out, workers=1, progress=False)
    return out


def _train(root, out, lr=1e-3, steps=2):
    cfg = TrainConfig(
        max_steps=steps,
        batch_size=4,
        lr=lr,
        val_every=steps,
        val_windows=4,
        logger="none",
        progress=False,
        accelerator="cpu",
    )
    return train_predictor(
        root, out, PredictorConfig.smoke(), "none", WindowConfig(fusion="none"), cfg, seed=0
    )


def test_checkpoint_round_trip_and_mismatch(tiny_data, tmp_path, monkeypatch):
    saved = []
    real_save = lit_train.save_predictor

    def keep(model, path, trained_as):
        saved.append(model)
        return real_save(model, path, trained_as)

    monkeypatch.setattr(lit_train, "save_predictor", keep)
    ckpt = _train(tiny_data, tmp_path / "m")
    assert ckpt.name == "model.pt" and ckpt.with_suffix(".json").is_file()
    model = load_predictor(ckpt, PredictorConfig.smoke(), "none")
    # the loaded (weights-only) model forecasts exactly what the trained one did
    (trained,) = saved
    trained.eval()
    ds = WindowDataset(tiny_data, "test", WindowConfig(fusion="none"))
    batch = torch.utils.data.default_collate([ds[i] for i in range(4)])
    with torch.inference_mode():
        torch.manual_seed(3)
        a = trained(batch, samples=2)
        torch.manual_seed(3)
        b = model(batch, samples=2)
    assert torch.equal(a["pred"], b["pred"]) and torch.equal(a["uncertainty"], b["uncertainty"])
    # a late-fusion predictor runs the very same backbone
    late = CooperativePredictor(PredictorConfig.smoke(), "late", "max")
    late.load_state_dict(model.state_dict())
    with pytest.raises(CheckpointMismatchError, match="hidden: checkpoint 4, config 8"):
        load_predictor(ckpt, PredictorConfig.smoke(hidden=8), "none")
    with pytest.raises(CheckpointMismatchError, match="fusion: checkpoint 'none', config 'early'"):
        load_predictor(ckpt, PredictorConfig.smoke(), "early")
    with pytest.raises(FileNotFoundError):
        load_predictor(tmp_path / "nope.ckpt", PredictorConfig.smoke(), "none")


def test_nan_loss_stops_training_with_a_message(tiny_data, tmp_path, monkeypatch):
    from coopuq.models import sogmp

    real = sogmp.SOGMPPredictor.forward

    def poisoned(self, *args, **kwargs):
        out = real(self, *args, **kwargs)
        if "loss" in out:
            out["loss"] = out["loss"] * torch.tensor(float("nan"))
        return out

    monkeypatch.setattr(sogmp.SOGMPPredictor, "forward", poisoned)
    with pytest.raises(NonFiniteLossError, match="training loss became nan at step 0"):
        _train(tiny_data, tmp_path / "nan")


@pytest.mark.slow
def test_smoke_sweep_runs_the_whole_paper(tmp_path):
    """`-m fusion=early,late,none` (make demo) at smoke scale: Table I, the policies of each
    mode trained and evaluated, NavMesh, Table II and Fig. 3 (about 4 minutes)."""
    sweep = tmp_path / "sweep"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "coopuq.run",
            "-m",
            "fusion=early,late,none",
            "scale=smoke",
            f"cache_dir={tmp_path / 'cache'}",
            f"hydra.sweep.dir={sweep}",
            "train.progress=false",
            "threads=1",
        ],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "sweep    job 1/3 done (fusion=early)" in r.stdout and "about" in r.stdout
    assert "sweep    job 3/3 done (fusion=none)" in r.stdout
    table2 = (sweep / "table2.md").read_text()
    rows = [ln for ln in table2.splitlines() if ln.startswith("| ") and "---" not in ln][1:]
    assert [r.split(" | ")[0].strip("| ") for r in rows] == [
        "NavMesh",
        "CMARL with uncertainty",
        "CMARL with uncertainty fusion",
        "CMARL with uncertainty fusion (CoopUQ)",
    ]
    assert (sweep / "fig3.png").stat().st_size > 10_000
    md = (sweep / "table1.md").read_text()
    for name in (
        "SOGMP++",
        "Late fusion (max)",
        "Late fusion (uncertainty)",
        "Early fusion",
        "Early + uncertainty fusion",
    ):
        assert name in md
    assert (sweep / "table1.csv").is_file() and (sweep / "table1.tex").is_file()
    assert (sweep / "fig4.png").stat().st_size > 10_000
    every = [json.loads(p.read_text()) for p in sweep.rglob("metrics.json")]
    assert sorted(j["job"] for j in every).count("navigate") == 4
    jobs = [j for j in every if j["job"] == "predict"]
    assert {j["fusion"] for j in jobs} == {"early", "late", "none"}
    # none and late share one trained checkpoint; one dataset for all
    assert len({j["dataset"] for j in jobs}) == 1
    ckpt = {j["fusion"]: j["checkpoint"] for j in jobs}
    assert ckpt["none"] == ckpt["late"] != ckpt["early"]
    assert all(Path(c).name == "model.pt" for c in ckpt.values())
    r = subprocess.run(
        [sys.executable, "-m", "coopuq.report", str(sweep), "--no-figure"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0 and "table1.md" in r.stdout
