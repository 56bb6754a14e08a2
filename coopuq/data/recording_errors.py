"""How reading a recording fails or complains: one-line errors and warnings naming the file."""

from __future__ import annotations

from pathlib import Path

__all__ = ["RecordingError", "RecordingWarning", "recording_error"]


class RecordingError(ValueError):
    """A recording that cannot be read as asked; the message is one line naming the file."""


class RecordingWarning(UserWarning):
    """A recording was read, but only after repairing or dropping something."""


def recording_error(path: Path | str, problem: object) -> RecordingError:
    """A RecordingError "<path>: <problem>", the problem squeezed onto one line of <= 300 chars."""
    text = " ".join(str(problem).split()) or type(problem).__name__
    return RecordingError(f"{path}: {text[:300]}")
