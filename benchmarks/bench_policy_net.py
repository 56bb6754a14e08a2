"""Policy network cost and speed on this CPU (coopuq.models.policy).

    python benchmarks/bench_policy_net.py [--presets smoke demo paper] [--threads 2]
        [--rounds 5] [--frames 6] [--channels 2] [--layouts] [--big-heap]
    python benchmarks/bench_policy_net.py --presets demo demo:conv_kernel=3:lstm_hidden=4

For each preset, at T = --frames map frames of --channels channels (default 6 × 2: the
uncertainty observation) and K = 2 neighbours (one of them masked):
- parameters of the actor and of a reward + cost critic;
- FLOPs per agent-step of one actor forward (torch.utils.flop_counter.FlopCounterMode at
  batch 1: convolutions and matrix products, 2 per multiply-add; element-wise work such as
  the gates and the norms is not counted);
- wall time, with torch.set_num_threads(--threads), of one actor forward (`act`, no grad) for
  B = 24 robots, and of one actor forward + backward (`evaluate`, then backward of the sum of
  log-probabilities and entropies) of a chunk batch L = 20 × N = 24 (480 samples), as the
  median and the minimum over --rounds rounds after one warm-up; within a round every preset
  (and, with --layouts, both memory layouts) is timed once in turn, so that load from other
  processes spreads over all of them.
--big-heap first raises glibc's mmap and trim thresholds to 1 GiB (mallopt), so that the
large activations of a chunk batch are recycled from the heap instead of being mapped,
page-faulted and unmapped on every call: a process-wide setting that a training job can make
once at start-up (measured here: about 40 % off the forward + backward of a demo chunk).
A preset written `demo:field=value:...` is that preset with fields overridden (numbers,
true/false, or comma-separated tuples such as conv_channels=4,8,8), to compare widths.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

from coopuq.models.policy import Actor, Critic, PolicyNetConfig, parameter_count  # noqa: E402

FORWARD_BATCH, CHUNK, CHUNK_BATCH, NEIGHBOURS = 24, 20, 24, 2


def observation(cfg: PolicyNetConfig, *lead: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """Random observations shaped as the RL side sends them (occupancy-like sparse maps)."""
    g = torch.Generator().manual_seed(seed)
    s = cfg.map_size
    maps = (torch.rand(*lead, cfg.map_frames, cfg.map_channels, s, s, generator=g) < 0.05).float()
    mask = torch.ones(*lead, NEIGHBOURS)
    mask[..., -1] = 0.0
    return {
        "maps": maps,
        "ego": torch.randn(*lead, cfg.ego_dim, generator=g),
        "neighbors": torch.randn(*lead, NEIGHBOURS, cfg.neighbor_dim, generator=g),
        "neighbor_mask": mask,
    }


def flops_per_agent_step(actor: Actor) -> int:
    obs = observation(actor.cfg, 1)
    with FlopCounterMode(display=False) as counter, torch.no_grad():
        actor.act(obs, actor.initial_hidden(1), torch.zeros(1, dtype=torch.bool))
    return counter.get_total_flops()


def timers(actor: Actor) -> dict[str, callable]:
    cfg = actor.cfg
    obs = observation(cfg, FORWARD_BATCH)
    hidden = actor.initial_hidden(FORWARD_BATCH)
    start = torch.zeros(FORWARD_BATCH, dtype=torch.bool)
    chunk = observation(cfg, CHUNK, CHUNK_BATCH, seed=1)
    hidden0 = actor.initial_hidden(CHUNK_BATCH)
    starts = torch.zeros(CHUNK, CHUNK_BATCH, dtype=torch.bool)
    starts[CHUNK // 2, ::3] = True
    actions = torch.randn(CHUNK, CHUNK_BATCH, cfg.action_dim)

    def forward():
        with torch.no_grad():
            actor.act(obs, hidden, start)

    def forward_backward():
        log_prob, entropy = actor.evaluate(chunk, hidden0, starts, actions)
        (log_prob.sum() + entropy.sum()).backward()
        actor.zero_grad(set_to_none=True)

    return {"forward": forward, "forward_backward": forward_backward}


def elapsed_ms(fn) -> float:
    start = time.perf_counter()
    fn()
    return (time.perf_counter() - start) * 1e3


def parse_value(text: str):
    if "," in text:
        return tuple(int(v) for v in text.split(",") if v)
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    return float(text) if "." in text else int(text)


def preset_config(spec: str, **fields) -> PolicyNetConfig:
    """`demo` or `demo:field=value:...` (module docstring)."""
    preset, *items = spec.split(":")
    overrides = dict(item.split("=", 1) for item in items)
    fields |= {k: parse_value(v) for k, v in overrides.items()}
    return getattr(PolicyNetConfig, preset)(**fields)


def use_big_heap(limit: int = 1 << 30) -> bool:
    """mallopt(M_MMAP_THRESHOLD, limit) and mallopt(M_TRIM_THRESHOLD, limit); False where
    there is no glibc."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(libc.mallopt(m_mmap_threshold, limit)) and bool(
        libc.mallopt(m_trim_threshold, limit)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--presets", nargs="+", default=["smoke", "demo", "paper"])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=6)
    parser.add_argument("--channels", type=int, default=2)
    parser.add_argument("--layouts", action="store_true", help="also time channels_last off")
    parser.add_argument("--big-heap", action="store_true", help="mallopt 1 GiB thresholds")
    args = parser.parse_args()
    heap = "default heap"
    if args.big_heap:
        heap = "big heap" if use_big_heap() else "big heap unavailable (no glibc)"
    torch.set_num_threads(args.threads)

    rows = {}
    for preset in args.presets:
        layouts = (True, False) if args.layouts else (None,)
        for layout in layouts:
            extra = {} if layout is None else {"channels_last": layout}
            fields = {"map_frames": args.frames, "map_channels": args.channels}
            cfg = preset_config(preset, **fields, **extra)
            torch.manual_seed(0)
            actor = Actor(cfg)
            name = preset if layout is None else f"{preset} channels_last={layout}"
            rows[name] = {
                "actor": parameter_count(actor),
                "critic": parameter_count(Critic(cfg, ("reward", "cost"))),
                "mflop": flops_per_agent_step(actor) / 1e6,
                "timers": timers(actor),
                "times": {"forward": [], "forward_backward": []},
            }
    for row in rows.values():  # warm-up
        for fn in row["timers"].values():
            fn()
    for _ in range(args.rounds):
        for row in rows.values():
            for what, fn in row["timers"].items():
                row["times"][what].append(elapsed_ms(fn))

    print(
        f"torch {torch.__version__}, {args.threads} threads, T = {args.frames}, "
        f"C = {args.channels}, {heap}, {args.rounds} rounds (median / min ms), "
        f"load average {os.getloadavg()[0]:.2f} at the end"
    )
    print(
        f"{'preset':44s} {'actor':>8s} {'critic':>8s} {'MFLOP/step':>10s} "
        f"{'fwd B=24':>15s} {'fwd+bwd 20x24':>17s}"
    )
    for name, row in rows.items():
        fwd, fb = row["times"]["forward"], row["times"]["forward_backward"]
        print(
            f"{name:44s} {row['actor']:8d} {row['critic']:8d} {row['mflop']:10.2f} "
            f"{statistics.median(fwd):7.1f} / {min(fwd):5.1f} "
            f"{statistics.median(fb):8.0f} / {min(fb):6.0f}"
        )


if __name__ == "__main__":
    main()
