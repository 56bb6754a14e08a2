"""A wall-clock bound for one fuzz example: a hang fails the example instead of the suite."""

from __future__ import annotations

import contextlib
import signal


class Hang(BaseException):
    """Raised in the main thread when the bound expires (not an Exception: nothing under test
    may swallow it)."""


@contextlib.contextmanager
def time_limit(seconds: float, what: str = "the call"):
    def expire(signum, frame):
        raise Hang(f"{what} still running after {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
