"""FPS (Table I): warm-up untimed, median over timed repeats, (min, max) spread, on a clock we
control, so the statistics are checked exactly."""

import gc

import pytest
import torch

from coopuq.data.windows import WindowConfig
from coopuq.lit import evaluate
from coopuq.lit.evaluate import EvalConfig, fps_summary, measure_fps


def test_fps_summary_is_the_median_and_the_extremes():
    assert fps_summary([10.0, 2.0, 20.0]) == (10.0, (2.0, 20.0))
    assert fps_summary([4.0, 1.0, 3.0, 2.0]) == (2.5, (1.0, 4.0))
    with pytest.raises(ValueError, match="at least one"):
        fps_summary([])


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class _Windows:
    """Stands in for WindowDataset: 5 windows of one value each."""

    def __init__(self, root, split, cfg, seed=0):
        assert split == "test" and cfg.delay == 0

    def __len__(self) -> int:
        return 5

    def __getitem__(self, k: int) -> dict:
        return {"past": torch.tensor([float(k)])}


class _Model(torch.nn.Module):
    """Each forecast advances the clock by the next of `durations` and records gc's state."""

    def __init__(self, clock: _Clock, durations: list[float]):
        super().__init__()
        self.clock, self.durations, self.gc_on = clock, list(durations), []

    def forward(self, batch: dict, samples: int) -> dict:
        assert batch["past"].shape == (1, 1)
        self.clock.now += self.durations.pop(0)
        self.gc_on.append(gc.isenabled())
        return {}


def test_warm_up_is_untimed_and_the_repeats_give_median_and_spread(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(evaluate.time, "perf_counter", clock)
    monkeypatch.setattr(evaluate, "WindowDataset", _Windows)
    cfg = EvalConfig(fps_windows=2, fps_repeats=3, fps_warmup=1)
    # 2 windows per pass: a slow warm-up (numba compiling), then repeats at 10, 20 and 2 FPS
    model = _Model(clock, [50.0, 50.0, 0.1, 0.1, 0.05, 0.05, 0.5, 0.5])
    assert gc.isenabled()
    fps, spread = measure_fps(model, None, WindowConfig(), cfg)
    assert fps == pytest.approx(10.0) and spread == pytest.approx((2.0, 20.0))
    assert model.durations == []  # exactly warm-up + repeats forecasts
    assert model.gc_on == [True, True] + [False] * 6  # gc paused while timing only
    assert gc.isenabled()


def test_fps_warmup_is_validated():
    with pytest.raises(ValueError, match="eval.fps_warmup"):
        EvalConfig(fps_warmup=-1)
