"""A short check of the GPU path, for a machine with CUDA (this project's CI has none).

    python benchmarks/gpu_check.py            # about a minute on one GPU

What runs on a GPU: the predictor's training (Lightning, `train.accelerator=auto`) and the
frozen predictor in the policy's loop (`rl.accelerator=cuda|auto`); the world, the policy's
networks and the PPO update stay on the CPU. This script checks, on the demo predictor (direct
decoder, untrained weights, B = 24 robots, M = 4 samples):

1. the backbone's deterministic path (the ConvLSTM encoding and the decoder of the latent
   mean, no sampling: the devices' generators differ) on CUDA equals the CPU's to 1e-4;
2. the eq. 9 entropy of the sampled forecasts is finite and in [0, 1] on CUDA;
3. the forward's wall time on each device (median of 20, after a warm-up);
4. a policy-loop run on CUDA (`benchmarks/bench_rl.py --method coopuq rl.accelerator=cuda`),
   whose observations must come back to the CPU for the networks.

It exits 1 with the failed check's line, 0 when every check passes.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

from coopuq.fusion import entropy
from coopuq.models.sogmp import PredictorConfig, SOGMPPredictor


def _median_ms(fn, device: torch.device, repeats: int = 20) -> float:
    fn()
    times = []
    for _ in range(repeats):
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        fn()
        if device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    return 1000 * statistics.median(times)


def _mean_path(model: SOGMPPredictor, past: torch.Tensor) -> torch.Tensor:
    mu, _ = model.latent(model.encode(past))
    return torch.sigmoid(model.decoder(mu))


def main() -> int:
    if not torch.cuda.is_available():
        print(f"no CUDA device for this torch ({torch.__version__}): nothing to check")
        return 1
    cuda, cpu = torch.device("cuda"), torch.device("cpu")
    torch.manual_seed(0)
    model = SOGMPPredictor(PredictorConfig.demo(decoder="direct")).eval()
    past = (torch.rand(24, 5, 64, 64) > 0.9).float()
    with torch.no_grad():
        ref = _mean_path(model, past)
        on_gpu = _mean_path(model.to(cuda), past.to(cuda)).cpu()
        err = (ref - on_gpu).abs().max().item()
        print(f"1. mean path CUDA vs CPU: max |diff| {err:.2e} (tolerance 1e-4)")
        if err > 1e-4:
            return 1
        unc = entropy(model(past.to(cuda), samples=4)["samples"])
        lo, hi = unc.min().item(), unc.max().item()
        print(f"2. eq. 9 uncertainty on CUDA in [{lo:.3f}, {hi:.3f}]")
        if not (torch.isfinite(unc).all() and lo >= 0 and hi <= 1):
            return 1
        gpu_ms = _median_ms(lambda: model(past.to(cuda), samples=4), cuda)
        model.to(cpu)
        cpu_ms = _median_ms(lambda: model(past, samples=4), cpu, repeats=5)
    print(f"3. forward, 24 robots x 4 samples: CPU {cpu_ms:.1f} ms, CUDA {gpu_ms:.1f} ms")
    bench = Path(__file__).with_name("bench_rl.py")
    cmd = [sys.executable, str(bench), "--method", "coopuq", "--iterations", "1"]
    print("4. " + " ".join(cmd[1:]) + " rl.accelerator=cuda")
    return subprocess.call([*cmd, "rl.accelerator=cuda"])


if __name__ == "__main__":
    sys.exit(main())
