"""Decompressing recording chunks with a cap on what they inflate to (bz2, lz4, zstd).

A ROS 1 bag or MCAP chunk of a few kilobytes can declare, and inflate to, gigabytes (a
decompression bomb); the readers decompress a chunk whole, so one such chunk would exhaust
memory before any check could run. `bounded(kind, data)` stops as soon as the output passes
`MAX_CHUNK_BYTES` and raises a one-line `ChunkTooLarge`. `install()` puts the bounded
decompressors into rosbags' tables (it has no option for a limit), so every reader of a
recording, ours (`ros1_reader`) and rosbags' (ROS 1 and MCAP), inflates at most that much.
"""

from __future__ import annotations

import bz2
from collections.abc import Callable

import lz4.frame

try:
    from compression import zstd  # Python 3.14
except ImportError:  # pragma: no cover - depends on the Python version
    from backports import zstd

MAX_CHUNK_BYTES = 512 << 20  # a chunk of LaserScans is a few MB; recorders default to 768 kB

_DECOMPRESSORS: dict[str, Callable[[], object]] = {
    "bz2": bz2.BZ2Decompressor,
    "lz4": lz4.frame.LZ4FrameDecompressor,
    "zstd": zstd.ZstdDecompressor,
}


class ChunkTooLarge(ValueError):
    """A chunk that inflates past MAX_CHUNK_BYTES."""


def bounded(kind: str, data: bytes, limit: int | None = None) -> bytes:
    """`data` decompressed as `kind` (bz2, lz4, zstd; several frames one after the other),
    refused as soon as the output passes `limit` bytes (default: MAX_CHUNK_BYTES).
    Truncated input is a ValueError."""
    limit = MAX_CHUNK_BYTES if limit is None else limit
    if kind in ("", "none"):
        if len(data) > limit:
            raise ChunkTooLarge(f"an uncompressed chunk of {len(data):,} bytes exceeds {limit:,}")
        return bytes(data)
    out, rest = bytearray(), bytes(data)
    while rest:
        decompressor = _DECOMPRESSORS[kind]()
        out += decompressor.decompress(rest, max_length=limit + 1 - len(out))
        if len(out) > limit:
            raise ChunkTooLarge(
                f"a {kind} chunk inflates past {limit:,} bytes (coopuq.data.bounded_decompress)"
            )
        if not decompressor.eof:
            raise ValueError(f"a {kind} chunk is truncated")
        rest = decompressor.unused_data
    return bytes(out)


def install() -> None:
    """The bounded decompressors in rosbags' ROS 1 and MCAP readers (idempotent)."""
    from rosbags.rosbag1 import reader as ros1
    from rosbags.rosbag2 import storage_mcap as mcap

    for kind in ("bz2", "lz4"):
        ros1.decompressors[kind] = lambda data, kind=kind: bounded(kind, data)
    for kind in ("lz4", "zstd"):
        mcap.DECOMPRESSORS[kind] = lambda data, size, kind=kind: _mcap_chunk(kind, data, size)


def _mcap_chunk(kind: str, data: bytes, declared: int) -> bytes:
    """An MCAP chunk: refused up front when its header declares more than the cap."""
    if declared > MAX_CHUNK_BYTES:
        raise ChunkTooLarge(
            f"a {kind} chunk declares {declared:,} bytes uncompressed, more than "
            f"{MAX_CHUNK_BYTES:,} (coopuq.data.bounded_decompress)"
        )
    return bounded(kind, data)
