"""Predictor cost and speed on this CPU.

    python benchmarks/bench_predictor.py [--repeats 30] [--threads 1 2] [--cost-only]

First, the cost per forecast of every backbone variant (eval mode, torch.inference_mode, one
window: batch 1, τ = 5, h = 5), at demo and paper widths, for each decoder (autoregressive,
direct) and static map (mean, log_odds), with M = 1 and M = 4 samples (M = 4: the evaluation's
default): FLOPs counted by torch.utils.flop_counter.FlopCounterMode (convolutions and matrix
products, 2 per multiply-add; element-wise work such as the LSTM gates is not counted), and the
wall time with torch.set_num_threads(2), as the median over --repeats rounds after warm-up,
with the interquartile range and the min–max; each round times every variant once in turn.

Then (skipped with --cost-only) the median wall time, with each of --threads, of:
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
import itertools
import statistics
import sys
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from _common import time_call  # noqa: E402
from torch import Tensor  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from coopuq.fusion import entropy  # noqa: E402
from coopuq.models import CooperativePredictor, PredictorConfig, SOGMPPredictor  # noqa: E402
from coopuq.models.sogmp import DECODERS, RolloutState  # noqa: E402
from coopuq.models.static_maps import STATIC_MAPS, mean_static_map  # noqa: E402

ROBOTS, SAMPLES = 3, 4
COST_THREADS = 2


class ReencodingSOGMP(SOGMPPredictor):
    """The straightforward multi-step SOGMP++: before each horizon step, run the ConvLSTM from
    a zero state over the whole history (the τ observed grids and the forecasts so far)."""

    def forward(self, past: Tensor, future: Tensor | None = None, samples: int = 1) -> dict:
        static = mean_static_map(past)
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


def forecast_flops(model: SOGMPPredictor, past: Tensor, samples: int) -> int:
    """FLOPs of one forecast of `past` with M samples (convolutions and matrix products)."""
    with torch.inference_mode(), FlopCounterMode(display=False) as counter:
        model(past, samples=samples)
    return counter.get_total_flops()


def forecast_call(model: SOGMPPredictor, past: Tensor, samples: int) -> Callable[[], object]:
    @torch.inference_mode()
    def call():
        return model(past, samples=samples)

    return call


def interleaved_times(calls: list[Callable[[], object]], repeats: int) -> list[list[float]]:
    """Wall times of `repeats` rounds, each timing every call once in turn (after 5 warm-up
    rounds), so that a burst of load on a shared machine hits every variant alike."""
    times = [[] for _ in calls]
    for _ in range(5):
        for fn in calls:
            fn()
    for _ in range(repeats):
        for fn, out in zip(calls, times, strict=True):
            out.extend(time_call(fn, 1, warmup=0))
    return times


def bench_cost(repeats: int) -> None:
    torch.set_num_threads(COST_THREADS)
    print(
        f"--- cost per forecast (batch 1, tau=5, h=5), torch threads {COST_THREADS}, "
        f"{repeats} interleaved rounds after 5 warm-up"
    )
    widths = {"demo": PredictorConfig.demo, "paper": PredictorConfig.paper}
    variants, calls, flops = [], [], []
    for (name, preset), decoder, static, m in itertools.product(
        widths.items(), DECODERS, STATIC_MAPS, (1, SAMPLES)
    ):
        torch.manual_seed(0)
        cfg = preset(decoder=decoder, static_map=static)
        model = SOGMPPredictor(cfg).eval()
        past = random_batch(cfg, 1, 0)["past"]
        variants.append((name, decoder, static, m))
        flops.append(forecast_flops(model, past, m))
        calls.append(forecast_call(model, past, m))
    times = interleaved_times(calls, repeats)
    print(
        f"{'widths':7}{'decoder':16}{'static':10}{'M':>2}{'MFLOPs':>9}"
        f"{'median ms':>11}{'IQR ms':>15}{'min-max ms':>15}"
    )
    for (name, decoder, static, m), f, t in zip(variants, flops, times, strict=True):
        q1, med, q3 = (1e3 * q for q in statistics.quantiles(t, n=4))
        print(
            f"{name:7}{decoder:16}{static:10}{m:>2}{f / 1e6:>9.1f}{med:>11.2f}"
            f"{f'{q1:.2f}-{q3:.2f}':>15}{f'{1e3 * min(t):.2f}-{1e3 * max(t):.2f}':>15}"
        )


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
    parser.add_argument("--cost-only", action="store_true", help="only the cost per forecast")
    args = parser.parse_args()
    if args.repeats < 4:
        parser.error(f"--repeats must be >= 4 for quartiles, got {args.repeats}")
    print(
        "parameters: paper "
        f"{sum(p.numel() for p in SOGMPPredictor(PredictorConfig.paper()).parameters()):,}, "
        f"demo {sum(p.numel() for p in SOGMPPredictor(PredictorConfig.demo()).parameters()):,}"
    )
    bench_cost(args.repeats)
    if not args.cost_only:
        for threads in args.threads:
            bench(threads, args.repeats)


if __name__ == "__main__":
    main()
