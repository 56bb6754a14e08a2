"""What machine a timing was measured on, as plain data for a job's metrics.json.

Table I's FPS and any other speed figure mean little without the hardware behind them; the
job that measures records this beside the figure, and the report names it.
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

CPUINFO = Path("/proc/cpuinfo")


def cpu_model(cpuinfo: Path = CPUINFO) -> str:
    """The CPU's model name (Linux: /proc/cpuinfo; elsewhere `platform.processor()`), or
    the machine type when neither names it."""
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as f:
            for line in f.read(1 << 20).splitlines():  # the first lines hold it; read bounded
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Model", "Hardware") and value.strip():
                    return " ".join(value.split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def describe_machine(threads: int, device: str = "cpu") -> dict:
    """{"cpu", "cores" (logical, this process may use), "threads" (torch's), "device"}."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 0
    return {"cpu": cpu_model(), "cores": cores, "threads": int(threads), "device": device}


def machine_text(machine: dict | None) -> str:
    """One phrase for a table's header, e.g. 'AMD EPYC 7B13, 2 cores, 2 torch threads, CPU'."""
    if not isinstance(machine, dict) or not machine.get("cpu"):
        return "hardware not recorded"
    parts = [str(machine["cpu"])]
    if isinstance(machine.get("cores"), int) and machine["cores"] > 0:
        parts.append(f"{machine['cores']} cores")
    if isinstance(machine.get("threads"), int) and machine["threads"] > 0:
        parts.append(f"{machine['threads']} torch thread{'s' * (machine['threads'] != 1)}")
    parts.append(str(machine.get("device") or "cpu").upper())
    return ", ".join(parts)
