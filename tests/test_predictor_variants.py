"""The backbone's variants: direct decoding and the authors' log-odds static map."""

from __future__ import annotations

import json
import math

import pytest
import torch
from torch import Tensor

from coopuq.models import SUPPORTED, CooperativePredictor, PredictorConfig, SOGMPPredictor
from coopuq.models.checkpoint import (
    CheckpointMismatchError,
    config_path,
    load_predictor,
    save_predictor,
)
from coopuq.models.static_maps import (
    accumulated_log_odds,
    log_odds_static_map,
    mean_static_map,
)
from coopuq.models.vae import kl_standard_normal

S = 16  # tiny grids: these tests check wiring, not learning
DIRECT = PredictorConfig.smoke(size=S, decoder="direct")
LOG_ODDS = PredictorConfig.smoke(size=S, static_map="log_odds")
LN_7_3 = 0.8472978603872037  # logit(0.7) = ln(0.7 / 0.3) = −logit(0.3), by hand


def windows(cfg: PredictorConfig, b: int = 2, k: int = 1, seed: int = 0) -> dict[str, Tensor]:
    g = torch.Generator().manual_seed(seed)
    s, tau, h = cfg.size, cfg.past, cfg.future
    return {
        "past": (torch.rand(b, tau, s, s, generator=g) < 0.2).float(),
        "future": (torch.rand(b, h, s, s, generator=g) < 0.2).float(),
        "delay": torch.arange(b) % 2,
        "neighbor_past": (torch.rand(b, k, tau, s, s, generator=g) < 0.2).float(),
        "neighbor_pose": (torch.rand(b, k, 3, generator=g) - 0.5) * 0.6,
        "neighbor_mask": torch.ones(b, k),
    }


def count_calls(module: torch.nn.Module, inputs: list | None = None) -> list:
    calls = []
    module.register_forward_hook(lambda _m, args, _out: calls.append(args[0].shape))
    if inputs is not None:
        module.register_forward_hook(lambda _m, args, _out: inputs.append(args[0].detach()))
    return calls


# -- configuration ---------------------------------------------------------------------------
def test_variant_fields_are_validated_in_one_line() -> None:
    with pytest.raises(ValueError, match=r"^predictor.decoder must be autoregressive or direct"):
        PredictorConfig(decoder="oneshot")
    with pytest.raises(ValueError, match=r"^predictor.static_map must be mean or log_odds"):
        PredictorConfig(static_map="logodds")
    assert PredictorConfig().decoder == "autoregressive" and PredictorConfig().static_map == "mean"


def test_checkpoint_saved_before_the_variants_loads_as_autoregressive_mean(tmp_path) -> None:
    cfg = PredictorConfig.smoke(size=S)
    path = save_predictor(CooperativePredictor(cfg, "none"), tmp_path / "model.pt", "none")
    meta = json.loads(config_path(path).read_text())
    del meta["predictor"]["decoder"], meta["predictor"]["static_map"]  # an older model.json
    config_path(path).write_text(json.dumps(meta))
    assert load_predictor(path, cfg, "none").cfg == cfg
    for variant in ({"decoder": "direct"}, {"static_map": "log_odds"}):
        with pytest.raises(CheckpointMismatchError, match=next(iter(variant))):
            load_predictor(path, PredictorConfig.smoke(size=S, **variant), "none")
    both = PredictorConfig.smoke(size=S, decoder="direct", static_map="log_odds")
    path = save_predictor(CooperativePredictor(both, "none"), tmp_path / "v.pt", "none")
    assert load_predictor(path, both, "none").backbone.decoder.net[-1].out_channels == 5


# -- static maps -----------------------------------------------------------------------------
def test_log_odds_static_map_by_hand() -> None:
    # One row of 6 cells over τ = 5 frames; column c is hit in the frames listed.
    hits = {0: [], 1: [0, 2, 4], 2: [0, 1, 2, 4], 3: [0, 1, 2, 3, 4], 4: [1]}
    past = torch.zeros(1, 5, 1, 6)
    for c, frames in hits.items():
        past[0, frames, 0, c] = 1.0
    past[0, :2, 0, 5] = 0.5  # two frames that are neither hit nor empty: no update
    past[0, 2:, 0, 5] = 1.0  # then 3 hits
    # l = (#hits − #empty) · ln(7/3), the prior logit(0.5) = 0 contributing nothing.
    want = torch.tensor([-5, 1, 3, 5, -3, 3], dtype=torch.float32) * LN_7_3
    torch.testing.assert_close(accumulated_log_odds(past)[0, 0], want)
    # p = σ(l): 3 hits of 5 → 0.7 < 0.8, not static; 4 → σ(2.54) = 0.927, static.
    assert math.isclose(1 / (1 + math.exp(-LN_7_3)), 0.7)
    static = log_odds_static_map(past)
    assert static.shape == (1, 1, 1, 6)
    assert static[0, 0, 0].tolist() == [0.0, 0.0, 1.0, 1.0, 0.0, 1.0]
    torch.testing.assert_close(mean_static_map(past)[0, 0, 0, 1], torch.tensor(0.6))


def test_log_odds_static_map_reaches_the_encoder_only() -> None:
    model = SOGMPPredictor(LOG_ODDS).eval()
    lstm_inputs, encoder_inputs = [], []
    count_calls(model.convlstm, lstm_inputs)
    count_calls(model.encoder, encoder_inputs)
    past = windows(LOG_ODDS)["past"]
    past[:, :, 3, 3] = 1.0  # one cell hit in every frame: static
    with torch.no_grad():
        model(past)
    assert len(lstm_inputs) == 9 and all(x.shape[1] == 1 for x in lstm_inputs)  # the grid
    static = log_odds_static_map(past)
    assert static[:, 0, 3, 3].eq(1).all()
    for x in encoder_inputs:
        torch.testing.assert_close(x[:, -1:], static, rtol=0, atol=0)
    mean_model = SOGMPPredictor(PredictorConfig.smoke(size=S))
    assert mean_model.convlstm.in_channels == 2 and model.convlstm.in_channels == 1


# -- direct decoding -------------------------------------------------------------------------
def test_direct_decoding_shapes_and_work() -> None:
    model = SOGMPPredictor(DIRECT).eval()
    lstm, enc, dec = (count_calls(m) for m in (model.convlstm, model.encoder, model.decoder))
    with torch.no_grad():
        out = model(windows(DIRECT)["past"], samples=3)
    h = DIRECT.future
    assert out["pred"].shape == (2, h, S, S) and out["samples"].shape == (3, 2, h, S, S)
    assert out["step_kl"].shape == (3, 2, 1)
    # τ ConvLSTM steps, one encoder pass for all draws, one decoder pass for M × B latents.
    assert (len(lstm), len(enc), len(dec)) == (DIRECT.past, 1, 1)
    assert enc[0][0] == 2 and dec[0][0] == 3 * 2
    torch.testing.assert_close(out["pred"], out["samples"].mean(0))


def test_direct_draws_differ_and_the_seed_fixes_them() -> None:
    model = SOGMPPredictor(DIRECT).eval()
    past = windows(DIRECT)["past"]
    runs = []
    for _ in range(2):
        torch.manual_seed(11)
        with torch.no_grad():
            runs.append(model(past, samples=3)["samples"])
    torch.testing.assert_close(runs[0], runs[1], rtol=0, atol=0)
    s = runs[0]
    assert not torch.allclose(s[0], s[1]) and not torch.allclose(s[1], s[2])
    torch.manual_seed(12)
    with torch.no_grad():
        assert not torch.equal(model(past, samples=3)["samples"], s)


def test_direct_loss_pays_one_kl_per_forecast() -> None:
    torch.manual_seed(0)
    model = SOGMPPredictor(DIRECT)
    batch = windows(DIRECT)
    gauss = []
    model.encoder.register_forward_hook(lambda _m, _a, out: gauss.append(out))
    out = model(batch["past"], batch["future"], samples=2)
    kl = kl_standard_normal(*gauss[0])  # (B,) the one latent of each window
    torch.testing.assert_close(out["step_kl"][:, :, 0], kl.expand(2, -1))
    torch.testing.assert_close(out["kl"], kl.mean() / DIRECT.future)
    torch.testing.assert_close(out["loss"], out["bce"] + DIRECT.kl_weight * out["kl"])
    out["loss"].backward()
    assert model.decoder.net[-1].weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="teacher forcing"):
        model(batch["past"], batch["future"], teacher_forcing=True)
    with pytest.raises(ValueError, match="future=5 steps, got labels for 3"):
        model(batch["past"], batch["future"][:, :3])


@pytest.mark.parametrize(
    "variant", [{"decoder": "direct"}, {"static_map": "log_odds"}], ids=["direct", "log_odds"]
)
def test_every_cooperative_mode_runs_on_the_variant(variant: dict) -> None:
    cfg = PredictorConfig.smoke(size=S, **variant)
    batch = windows(cfg)
    shape = (2, cfg.future, S, S)
    for fusion, aggregates in SUPPORTED.items():
        for aggregate in aggregates:
            model = CooperativePredictor(cfg, fusion, aggregate)
            out = model.train()(batch)
            assert out["pred"].shape == shape and torch.isfinite(out["loss"]), fusion
            with torch.no_grad():
                out = model.eval()(batch, samples=2)
                msg = model.messages(batch, samples=2)
            assert out["pred"].shape == out["uncertainty"].shape == shape
            assert torch.isfinite(out["loss"]) and ((out["pred"] >= 0) & (out["pred"] <= 1)).all()
            if "forecast" in msg:
                assert msg["forecast"].shape == shape
