"""What every benchmark script shares: pinning to one core and timing calls."""

from __future__ import annotations

import os
import time
from collections.abc import Callable


def pin_to_one_core() -> str:
    """Pin this process to its first allowed CPU (the targets are per core); say what happened."""
    if hasattr(os, "sched_setaffinity"):
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned (no sched_setaffinity)"


def time_call(fn: Callable[[], object], calls: int, warmup: int = 20) -> list[float]:
    """Wall-clock seconds of each of `calls` calls after `warmup` untimed ones."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return times
