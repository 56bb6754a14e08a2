"""The project's one way of writing, checking and locking files.

- `atomic_write(path)`: a context manager yielding a temporary sibling to write; on success it
  is fsynced and renamed over `path`, on any error (Ctrl-C included) it is removed. Readers
  never see a half-written file under its final name.
- Temporary names carry a marker, `.<name>.coopuq-tmp-<owner>-<pid>-<random><suffix>`: a tool
  that cleans up after a crash removes only temporaries with its own `owner` marker, never a
  file it did not create (`stale_temporaries`).
- `orphaned_temporaries(path, owner)`: those of `path` whose writing process is dead.
- `file_sha256(path)`: the checksum every cached artifact and shard is reused against.
- `DirectoryLock(dir)`: an exclusive, non-blocking lock on a directory (flock on a lock file
  inside it that records the holder's process id); a second holder fails at once with a
  one-line `LockedError` naming the holder. The kernel releases it when the holder dies.
  The lock file is opened without following a symbolic link (a link planted there would
  otherwise have its target truncated).
- `open_regular(path)`, `read_bytes(path, limit)`, `read_text(path, limit)`: what the project
  reads must be a regular file (a FIFO would block, `/dev/zero` never ends), checked with
  fstat before a byte is read, and no larger than `limit`; `follow=False` also refuses a
  symbolic link. Each refusal is a one-line `UnsafeFileError` naming the path.
- `read_json(path)`: `read_text`, parsed; every problem is a ValueError.
- `named(err, path)`, `os_error_line(err)`: an OSError that names no file (a full disk's
  "[Errno 28]") made to name the one being written, and one line for a CLI to print.
- `inside(root, rel)`: whether `root/rel` resolves inside `root` with no symbolic link on the
  way (what a cleanup may delete).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import shutil
import stat
from collections.abc import Iterator
from pathlib import Path

TMP_TAG = ".coopuq-tmp-"
LOCK_NAME = ".coopuq.lock"
_TMP_RE = re.compile(r"^\.(?P<name>.+)\.coopuq-tmp-(?P<owner>[0-9A-Za-z_]+)-(?P<pid>\d+)-[0-9a-f]+")


class LockedError(ValueError):
    """Another process holds the lock (message names the directory and the holder's pid)."""


class UnsafeFileError(ValueError):
    """A file the project would read or write is a link, not a regular file, or too large."""


MiB = 1 << 20
JSON_LIMIT = 64 * MiB  # index.json, build.json, DONE.json, metrics.json, model.json
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_KINDS = {
    stat.S_IFIFO: "a FIFO",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a directory",
}


def _open_error(path: Path, err: OSError, what: str) -> Exception:
    if err.errno == errno.ELOOP:
        return UnsafeFileError(
            f"{path}: {what} is a symbolic link; coopuq does not follow one here"
        )
    return err


def open_regular(path: Path, follow: bool = True, what: str = "the file") -> int:
    """A read-only descriptor of the regular file `path`, checked before anything is read: a
    FIFO, device, socket or directory (and, with `follow=False`, a symbolic link) is an
    UnsafeFileError. O_NONBLOCK keeps the open itself from waiting on a FIFO's writer."""
    path = Path(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags | (0 if follow else _NOFOLLOW))
    except OSError as err:
        raise _open_error(path, err, what) from None
    mode = os.fstat(fd).st_mode
    if not stat.S_ISREG(mode):
        os.close(fd)
        kind = _KINDS.get(stat.S_IFMT(mode), "not a regular file")
        raise UnsafeFileError(f"{path}: {what} is {kind}, not a regular file")
    os.set_blocking(fd, True)
    return fd


def read_bytes(path: Path, limit: int = JSON_LIMIT, follow: bool = True, what: str = "the file"):
    """The bytes of the regular file `path`, refused (UnsafeFileError) beyond `limit` bytes."""
    fd = open_regular(path, follow, what)
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        data = f.read(limit + 1) if size <= limit else b""
    if size > limit or len(data) > limit:
        raise UnsafeFileError(
            f"{path}: {what} holds {max(size, len(data)):,} bytes, more than the "
            f"{limit:,} it may hold"
        )
    return data


def read_text(path: Path, limit: int = JSON_LIMIT, follow: bool = True, what: str = "the file"):
    """`read_bytes` decoded as UTF-8 (a UnicodeDecodeError is the caller's to name)."""
    return read_bytes(path, limit, follow, what).decode("utf-8")


def read_json(path: Path, limit: int = JSON_LIMIT, follow: bool = True, what: str = "the file"):
    """The JSON in the regular file `path` (`read_text`'s checks); every problem, absurd
    nesting included, is a ValueError (UnsafeFileError, UnicodeDecodeError, JSONDecodeError)."""
    text = read_text(path, limit, follow, what)
    try:
        return json.loads(text)
    except RecursionError:
        raise ValueError(f"{path}: {what} is nested too deeply to read") from None


def inside(root: Path, rel: str | Path) -> bool:
    """Whether `root / rel` lies inside `root` with no symbolic link among its parents: what
    a cleanup of `root` may delete (a link itself is deleted, not what it points to)."""
    root = Path(root)
    target = root / rel
    try:
        parent = target.parent.resolve(strict=False)
        top = root.resolve(strict=False)
    except (OSError, RuntimeError):
        return False
    if parent != top and top not in parent.parents:
        return False
    probe = root
    for part in Path(rel).parts[:-1]:
        probe = probe / part
        if probe.is_symlink():
            return False
    return True


def temporary_sibling(path: Path, owner: str = "io") -> Path:
    """A unique hidden name next to `path`, with the same suffix (writers infer formats)."""
    path = Path(path)
    if not re.fullmatch(r"[0-9A-Za-z_]+", owner):
        raise ValueError(f"temporary-file owner must be alphanumeric, got {owner!r}")
    token = secrets.token_hex(4)
    return path.with_name(f".{path.name}{TMP_TAG}{owner}-{os.getpid()}-{token}{path.suffix}")


def temporary_owner(path: Path) -> str | None:
    """The owner marker of a temporary made by `temporary_sibling`, else None."""
    m = _TMP_RE.match(Path(path).name)
    return m.group("owner") if m else None


def stale_temporaries(directory: Path, owner: str) -> list[Path]:
    """Temporaries in `directory` that carry `owner`'s marker (and only those)."""
    directory = Path(directory)
    if not directory.is_dir():
        return []
    return sorted(p for p in directory.glob(f".*{TMP_TAG}*") if temporary_owner(p) == owner)


def process_alive(pid: int) -> bool:
    """Whether a process with this id exists (owned by anyone)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def orphaned_temporaries(path: Path, owner: str) -> list[Path]:
    """Temporaries of `path` with `owner`'s marker whose writing process is gone (killed
    mid-write); a writer still running beside them keeps its own."""
    path = Path(path)
    orphans = []
    for tmp in stale_temporaries(path.parent, owner):
        m = _TMP_RE.match(tmp.name)
        if m and m.group("name") == path.name and not process_alive(int(m.group("pid"))):
            orphans.append(tmp)
    return orphans


def _fsync_dir(directory: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_write(path: Path, owner: str = "io", fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write; rename it to `path` when the block succeeds.

    The temporary is removed on any exception; `path` is untouched unless the block succeeds.
    """
    path = Path(path)
    tmp = temporary_sibling(path, owner)
    try:
        yield tmp
        if fsync and tmp.is_file():
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
        if fsync:
            _fsync_dir(path.parent)
    except BaseException as err:
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        if isinstance(err, OSError) and err.filename is None:
            raise named(err, path) from None
        raise


def named(err: OSError, path: Path) -> OSError:
    """`err` naming `path` when it names no file (a write or fsync that fails on a full disk
    says only "[Errno 28] No space left on device"); the same subclass (errno maps to it)."""
    if err.filename is not None or err.errno is None:
        return err
    return OSError(err.errno, err.strerror or os.strerror(err.errno), str(path))


def os_error_line(err: OSError) -> str:
    """One line for a failed read or write: `path: reason` (`path -> other: reason` for a
    rename), without Python's "[Errno N]" prefix; the plain message when no file is named."""
    if err.filename is not None and err.strerror:
        target = f" -> {err.filename2}" if err.filename2 is not None else ""
        return f"{err.filename}{target}: {err.strerror}"
    return " ".join(str(err).split()) or type(err).__name__


def write_bytes_atomic(path: Path, data: bytes, owner: str = "io") -> Path:
    with atomic_write(path, owner) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text_atomic(path: Path, text: str, owner: str = "io") -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"), owner)


def write_json_atomic(path: Path, data, owner: str = "io", indent: int = 2) -> Path:
    """JSON with sorted keys (same data, same bytes), written atomically."""
    text = json.dumps(data, indent=indent, sort_keys=True, allow_nan=False) + "\n"
    return write_text_atomic(path, text, owner)


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


class DirectoryLock:
    """Exclusive lock on `directory` for one process; fails at once if another holds it.

    `with DirectoryLock(out, what="build"):` creates `out` if needed. The lock file stays
    behind (removing it would race with a process that has just opened it); it is harmless.
    """

    def __init__(self, directory: Path, what: str = "job"):
        self.directory = Path(directory)
        self.what = what
        self._fd: int | None = None

    @property
    def path(self) -> Path:
        return self.directory / LOCK_NAME

    def holder(self) -> str:
        try:
            return read_text(self.path, limit=64, follow=False).strip() or "unknown"
        except (OSError, ValueError):
            return "unknown"

    def acquire(self) -> DirectoryLock:
        self.directory.mkdir(parents=True, exist_ok=True)
        flags = os.O_RDWR | os.O_CREAT | os.O_NONBLOCK | _NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(self.path, flags, 0o644)
        except OSError as err:
            raise _open_error(self.path, err, "the lock file") from None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise UnsafeFileError(f"{self.path}: the lock file is not a regular file")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise LockedError(
                    f"{self.directory}: in use by another {self.what} (process {self.holder()}); "
                    "wait for it to finish or choose another directory"
                ) from None
            raise
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        os.fsync(fd)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DirectoryLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
