"""Build worker processes that never outlive the build that started them.

- Ctrl-C: the terminal sends SIGINT to the whole process group. Workers ignore it, so only the
  main process reacts: it cancels what has not started, stops the running workers and lets the
  KeyboardInterrupt through (the CLI prints one line and exits with 130). No worker prints a
  traceback.
- The main process killed (even with SIGKILL): on Linux the kernel sends every worker SIGKILL
  as its parent dies (`PR_SET_PDEATHSIG`); elsewhere a thread in each worker polls its parent
  and exits when it is gone.

A worker killed mid-shard leaves at most a temporary file with the build's marker, which the
next build removes.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>
PARENT_POLL_S = 0.5
STOP_GRACE_S = 2.0


class WorkerDied(ChildProcessError):
    """A worker process ended without reporting (killed by the system, out of memory)."""


def _die_with_parent_linux() -> bool:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _worker_init(parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if not (sys.platform.startswith("linux") and _die_with_parent_linux()):
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os._exit(1)


def _stop(pool: ProcessPoolExecutor, before: set) -> None:
    pool.shutdown(wait=False, cancel_futures=True)
    ours = [p for p in multiprocessing.active_children() if p not in before]
    for proc in ours:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + STOP_GRACE_S
    for proc in ours:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join(STOP_GRACE_S)


def run_in_workers(
    fn: Callable, tasks: Iterable, workers: int, on_done: Callable[[object, object], None]
) -> None:
    """Run `fn(task)` for every task in `workers` spawned processes; `on_done(task, result)`
    runs in this process as each one finishes. Any exception here (Ctrl-C included) or in a
    task stops every worker before it propagates."""
    ctx = multiprocessing.get_context("spawn")
    before = set(multiprocessing.active_children())
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(os.getpid(),)
    )
    try:
        futures = {pool.submit(fn, task): task for task in tasks}
        for fut in as_completed(futures):
            on_done(futures[fut], fut.result())
    except BrokenProcessPool as err:
        _stop(pool, before)
        raise WorkerDied(
            "a build worker died without reporting (killed by the system, out of memory?); "
            "rerun to resume"
        ) from err
    except BaseException:
        _stop(pool, before)
        raise
    pool.shutdown(wait=True)
