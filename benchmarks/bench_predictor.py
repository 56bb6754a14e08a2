"""Predictor speed on this CPU, with 1 and 2 torch threads.

    python benchmarks/bench_predictor.py [--repeats 30] [--threads 1 2]

Prints the median wall time (eval mode, torch.inference_mode, after warm-up) of:
(a) at paper widths, one forecast (τ = 5, h = 5, batch 1, one sample) of the stateful rollout
    (τ + h − 1 = 9 ConvLSTM steps) against a straightforward SOGMP++ rollout that re-encodes
    the whole growing history through the ConvLSTM before every horizon step (35 steps);
    both share the weights, and their forecasts are checked to be identical for one seed;
(b) at demo widths, cooperative late fusion with uncertainty for 3 robots, M = 4 samples each,
    warping and fusion included, as
    - team step: the 3 robots' forecasts in one batch, then each robot fuses the other two's
      (what a simulator running the whole team does each step), → forecasts/s per robot;
    - one robot: its own forecast, then fusing the 2 it received (a robot on its own CPU);
    - `CooperativePredictor.forward` of one ego window with 2 neighbours' windows (the offline
      evaluation path, which forecasts the neighbours too).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from _common import time_call  # noqa: E402
from torch import Tensor  # noqa: E402

from coopuq.fusion import entropy  # noqa: E402
from coopuq.models import CooperativePredictor, PredictorConfig, SOGMPPredictor  # noqa: E402
from coopuq.models.sogmp import RolloutState, static_map  # noqa: E402

ROBOTS, SAMPLES = 3, 4


class ReencodingSOGMP(SOGMPPredictor):
    """The straightforward multi-step SOGMP++: before each horizon step, run the ConvLSTM from
    a zero state over the whole history (the τ observed grids and the forecasts so far)."""

    def forward(self, past: Tensor, future: Tensor | None = None, samples: int = 1) -> dict:
        static = static_map(past)
        history, preds = list(past.unbind(1)), []
        for _ in range(self.cfg.future):
            state = RolloutState(self.convlstm.initial_state(static), static)
            for grid in history:
                state = self.step(state, grid)
            logits, _ = self.decode_step(state)
            preds.append(torch.sigmoid(logits))
            history.append(preds[-1])
        return {"pred": torch.stack(preds, dim=1)}


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    return statistics.median(time_call(fn, repeats, warmup))


def random_batch(cfg: PredictorConfig, b: int, k: int, seed: int = 0) -> dict[str, Tensor]:
    g = torch.Generator().manual_seed(seed)
    s, tau = cfg.size, cfg.past
    pose = (torch.rand(b, k, 3, generator=g) - 0.5) * torch.tensor([4.0, 4.0, 6.0])
    return {
        "past": (torch.rand(b, tau, s, s, generator=g) < 0.05).float(),
        "delay": torch.full((b,), 2),
        "neighbor_past": (torch.rand(b, k, tau, s, s, generator=g) < 0.05).float(),
        "neighbor_pose": pose,
        "neighbor_mask": torch.ones(b, k),
    }


def team_inputs(batch: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
    """The 3 robots' own windows (3, τ, S, S), and for each robot as ego the other two's
    poses (3, 2, 3) — reusing the one batch's geometry, which is enough for timing."""
    windows = torch.cat([batch["past"], batch["neighbor_past"][0]])
    pose = batch["neighbor_pose"][0]
    geometry = {
        "delay": torch.full((ROBOTS,), 2),
        "neighbor_pose": torch.stack([pose, pose.flip(0), pose]),
        "neighbor_mask": torch.ones(ROBOTS, ROBOTS - 1),
    }
    return windows, geometry


def fuse_team(model: CooperativePredictor, windows: Tensor, geometry: dict) -> Tensor:
    """One team step: every robot forecasts (M samples), then fuses the others' forecasts."""
    out = model.backbone(windows, samples=SAMPLES)
    p, u = out["pred"], entropy(out["samples"])
    others = torch.tensor([[j for j in range(ROBOTS) if j != i] for i in range(ROBOTS)])
    pred, _ = model.fuse(p, p[others], geometry, u, u[others])
    return pred


def fuse_one(model: CooperativePredictor, window: Tensor, msgs: dict, geometry: dict) -> Tensor:
    """One robot's step: its own forecast, then fusion with the 2 received forecasts."""
    out = model.backbone(window, samples=SAMPLES)
    pred, _ = model.fuse(
        out["pred"], msgs["forecast"], geometry, entropy(out["samples"]), msgs["uncertainty"]
    )
    return pred


def bench(threads: int, repeats: int) -> None:
    torch.set_num_threads(threads)
    print(f"--- torch threads: {threads}")
    paper = PredictorConfig.paper()
    ours = SOGMPPredictor(paper).eval()
    naive = ReencodingSOGMP(paper).eval()
    naive.load_state_dict(ours.state_dict())
    past = random_batch(paper, 1, 0)["past"]
    with torch.inference_mode():
        torch.manual_seed(0)
        a = ours(past)["pred"]
        torch.manual_seed(0)
        b = naive(past)["pred"]
        assert torch.allclose(a, b, atol=1e-5), "the two rollouts must agree"
        t_ours = median_time(lambda: ours(past), repeats)
        t_naive = median_time(lambda: naive(past), repeats)
    print(
        f"(a) paper widths, one forecast (τ=5, h=5, batch 1): stateful {1e3 * t_ours:6.1f} ms   "
        f"re-encoding {1e3 * t_naive:6.1f} ms   ({t_naive / t_ours:.1f}x)"
    )

    demo = PredictorConfig.demo()
    model = CooperativePredictor(demo, "late", "uncertainty").eval()
    batch = random_batch(demo, 1, ROBOTS - 1)
    windows, geometry = team_inputs(batch)
    with torch.inference_mode():
        msgs = model.messages({"past": batch["neighbor_past"][0]}, samples=SAMPLES)
        msgs = {key: v.unsqueeze(0) for key, v in msgs.items()}
        one_geometry = {key: batch[key] for key in ("delay", "neighbor_pose", "neighbor_mask")}
        t_team = median_time(lambda: fuse_team(model, windows, geometry), repeats)
        t_one = median_time(lambda: fuse_one(model, batch["past"], msgs, one_geometry), repeats)
        t_fwd = median_time(lambda: model(batch, samples=SAMPLES), repeats)
    print(
        f"(b) demo widths, late + uncertainty, {ROBOTS} robots x M={SAMPLES} samples "
        "(warping and fusion included):"
    )
    print(
        f"    team step        {1e3 * t_team:6.1f} ms  -> {1 / t_team:6.1f} forecasts/s per robot"
        f"  (target >= 10 Hz: {'ok' if 1 / t_team >= 10 else 'MISSED'})"
    )
    print(f"    one robot        {1e3 * t_one:6.1f} ms  -> {1 / t_one:6.1f} Hz on its own CPU")
    print(f"    forward (eval)   {1e3 * t_fwd:6.1f} ms  -> {1 / t_fwd:6.1f} fused forecasts/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    print(
        "parameters: paper "
        f"{sum(p.numel() for p in SOGMPPredictor(PredictorConfig.paper()).parameters()):,}, "
        f"demo {sum(p.numel() for p in SOGMPPredictor(PredictorConfig.demo()).parameters()):,}"
    )
    for threads in args.threads:
        bench(threads, args.repeats)


if __name__ == "__main__":
    main()
