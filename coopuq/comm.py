"""What robots send each other, encoded as bytes; bandwidth is measured here (Table I).

Three message kinds, one per cooperation strategy (paper §IV-B):

- ``scan`` (early fusion): a LiDAR scan and the pose it was taken at. Ranges are quantised to
  ``quantum`` metres as uint16; beams at or beyond ``max_range`` (no hit) use a reserved code
  and decode to exactly ``max_range``.
- ``forecast`` (late fusion): the h-step occupancy forecast and, optionally, its uncertainty
  map, each quantised to ``bits`` bits per cell.
- ``features`` (middle fusion): encoded features as float16 (or float32).

Wire format, all little-endian. A 30-byte header::

    magic b"CQ" | version u8 | kind u8 | sender u16 | step u32 | stamp f64 | x, y, theta f32

then a kind-specific block of sizes and settings, then one zlib stream (level 6) that holds the
payload. The decoders check every part, so a truncated, corrupt or wrong-length message raises
``ValueError`` naming the problem instead of returning garbage.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "KINDS",
    "MAGIC",
    "VERSION",
    "Header",
    "bandwidth",
    "decode",
    "decode_features",
    "decode_forecast",
    "decode_header",
    "decode_scan",
    "encode_features",
    "encode_forecast",
    "encode_scan",
    "measure_bandwidth",
]

MAGIC = b"CQ"
VERSION = 1
KINDS: dict[str, int] = {"scan": 1, "forecast": 2, "features": 3}
_KIND_NAMES = {code: name for name, code in KINDS.items()}
_FUSION_KINDS = {"early": "scan", "late": "forecast", "middle": "features"}
ZLIB_LEVEL = 6
MAX_RANGE_CODE = 0xFFFF  # reserved uint16 code: the beam hit nothing within max_range

_HEADER = struct.Struct("<2sBBHIdfff")
_SCAN_META = struct.Struct("<Idd")  # beams, max_range, quantum
_FORECAST_META = struct.Struct("<HHHBB")  # h, rows, cols, bits, has uncertainty
_FEATURES_META = struct.Struct("<HHHB")  # channels, rows, cols, dtype code
_FEATURE_DTYPES: dict[str, int] = {"float16": 1, "float32": 2}
_FEATURE_DTYPE_NAMES = {code: name for name, code in _FEATURE_DTYPES.items()}


@dataclass(frozen=True, eq=False)
class Header:
    """The fields every message starts with; ``pose`` is (3,) float32 (x, y, theta), read-only."""

    kind: str
    sender: int
    step: int
    stamp: float
    pose: np.ndarray


def _to_numpy(x: Any) -> np.ndarray:
    """numpy view of an array-like or a torch tensor (detached, moved to the CPU)."""
    if hasattr(x, "detach"):
        x = x.detach().cpu()
    return np.asarray(x)


def _pack_header(kind: str, pose: Any, sender: int, step: int, stamp: float) -> bytes:
    """The 30-byte header; validates that every field fits its wire type."""
    for name, value, top in (("sender", sender, 0xFFFF), ("step", step, 0xFFFFFFFF)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an int, got {value!r}")
        if not 0 <= value <= top:
            raise ValueError(f"{name} must be in [0, {top}], got {value}")
    stamp = float(stamp)
    if not math.isfinite(stamp):
        raise ValueError(f"stamp must be finite, got {stamp}")
    p = _to_numpy(pose).astype(np.float64)
    if p.shape != (3,):
        raise ValueError(f"pose must have shape (3,), got {p.shape}")
    p32 = p.astype(np.float32)
    if not np.all(np.isfinite(p32)):
        raise ValueError(f"pose must be finite in float32, got {p}")
    x, y, th = (float(v) for v in p32)
    return _HEADER.pack(MAGIC, VERSION, KINDS[kind], int(sender), int(step), stamp, x, y, th)


def decode_header(data: bytes) -> Header:
    """The header of a message of any kind; raises ValueError if it is short or corrupt."""
    buf = bytes(data)
    if len(buf) < _HEADER.size:
        raise ValueError(f"truncated message: {len(buf)} bytes, the header needs {_HEADER.size}")
    magic, version, code, sender, step, stamp, x, y, th = _HEADER.unpack_from(buf)
    if magic != MAGIC:
        raise ValueError(f"bad magic {magic!r}, expected {MAGIC!r}: not a coopuq message")
    if version != VERSION:
        raise ValueError(f"unsupported version {version}, this decoder reads {VERSION}")
    if code not in _KIND_NAMES:
        raise ValueError(f"unknown message kind code {code}, expected one of {sorted(_KIND_NAMES)}")
    pose = np.array([x, y, th], dtype=np.float32)
    pose.setflags(write=False)
    return Header(_KIND_NAMES[code], sender, step, stamp, pose)


def _open(data: bytes, kind: str, meta: struct.Struct) -> tuple[Header, tuple, bytes]:
    """(header, unpacked meta block, compressed payload) of a message that must be `kind`."""
    header = decode_header(data)
    if header.kind != kind:
        raise ValueError(f"wrong message kind: expected {kind!r}, got {header.kind!r}")
    buf = bytes(data)
    end = _HEADER.size + meta.size
    if len(buf) < end:
        raise ValueError(f"truncated {kind} message: {len(buf)} bytes, its sizes end at {end}")
    return header, meta.unpack_from(buf, _HEADER.size), buf[end:]


def _inflate(blob: bytes, expected: int, kind: str) -> bytes:
    """Decompress exactly `expected` bytes from one complete zlib stream, or raise ValueError."""
    stream = zlib.decompressobj()
    try:
        # The size is known, so never inflate more than one byte past it (no zlib bombs).
        raw = stream.decompress(blob, expected + 1)
    except zlib.error as exc:
        raise ValueError(f"corrupt {kind} payload: zlib error: {exc}") from exc
    if len(raw) > expected:
        raise ValueError(f"wrong-length {kind} payload: more than the {expected} bytes declared")
    if not stream.eof:
        raise ValueError(f"truncated {kind} payload: the zlib stream ends early")
    if stream.unused_data:
        raise ValueError(f"{kind} message has {len(stream.unused_data)} trailing bytes")
    if len(raw) != expected:
        raise ValueError(f"wrong-length {kind} payload: {len(raw)} bytes, expected {expected}")
    return raw


def _dims(shape: tuple[int, ...], names: str, what: str) -> None:
    """Check that each size is in [1, 65535] (u16 on the wire)."""
    for name, n in zip(names.split(","), shape, strict=True):
        if not 1 <= n <= 0xFFFF:
            raise ValueError(f"{what} {name.strip()} must be in [1, 65535], got {n}")


def encode_scan(
    ranges: Any,
    pose: Any,
    sender: int,
    step: int,
    stamp: float,
    max_range: float = 7.0,
    quantum: float = 0.01,
) -> bytes:
    """Early-fusion message: ranges (B,) metres and the (3,) world pose they were taken at.

    Ranges below `max_range` decode within quantum / 2; ranges >= max_range (including +inf)
    mean "no hit" and decode to exactly max_range. NaN or negative ranges raise ValueError.
    """
    r = _to_numpy(ranges).astype(np.float64)
    if r.ndim != 1 or not 1 <= r.size <= 0xFFFFFFFF:
        raise ValueError(f"ranges must have shape (B,) with B >= 1, got {r.shape}")
    max_range, quantum = float(max_range), float(quantum)
    if not (math.isfinite(max_range) and max_range > 0 and math.isfinite(quantum) and quantum > 0):
        raise ValueError(f"max_range, quantum must be finite and > 0, got {max_range}, {quantum}")
    if round(max_range / quantum) >= MAX_RANGE_CODE:
        raise ValueError(f"max_range / quantum = {max_range / quantum:.0f} does not fit uint16")
    if np.any(np.isnan(r)) or np.any(r < 0):
        raise ValueError("ranges must be >= 0 and not NaN")
    miss = r >= max_range
    codes = np.where(miss, MAX_RANGE_CODE, np.rint(np.where(miss, 0.0, r) / quantum))
    payload = zlib.compress(codes.astype("<u2").tobytes(), ZLIB_LEVEL)
    meta = _SCAN_META.pack(r.size, max_range, quantum)
    return _pack_header("scan", pose, sender, step, stamp) + meta + payload


def decode_scan(data: bytes) -> tuple[Header, np.ndarray]:
    """(header, ranges (B,) float32) of an early-fusion message."""
    header, (beams, max_range, quantum), blob = _open(data, "scan", _SCAN_META)
    if beams < 1 or not (0 < quantum and 0 < max_range < MAX_RANGE_CODE * quantum):
        raise ValueError(f"corrupt scan sizes: {beams} beams, range {max_range}, quantum {quantum}")
    codes = np.frombuffer(_inflate(blob, 2 * beams, "scan"), dtype="<u2")
    top = np.float32(max_range)
    # A hit just under max_range can round up to it; keep it below so "r >= max_range" still
    # means "no hit" downstream (the error stays within quantum / 2).
    hits = np.minimum(codes * quantum, np.nextafter(top, np.float32(0))).astype(np.float32)
    return header, np.where(codes == MAX_RANGE_CODE, top, hits)


def _quantise_unit(x: np.ndarray, bits: int, name: str) -> bytes:
    """Values in [0, 1] as round(x * (2**bits - 1)), uint8 for bits <= 8 else uint16."""
    if not (np.all(np.isfinite(x)) and np.all((x >= 0) & (x <= 1))):
        raise ValueError(f"{name} must be finite and in [0, 1]")
    dtype = "u1" if bits <= 8 else "<u2"
    return np.rint(x * (2**bits - 1)).astype(dtype).tobytes()


def encode_forecast(
    probs: Any,
    pose: Any,
    sender: int,
    step: int,
    stamp: float,
    uncertainty: Any = None,
    bits: int = 8,
) -> bytes:
    """Late-fusion message: probs (h, S, S) in [0, 1] and optional uncertainty (h, S, S) in [0, 1].

    Each map is quantised to `bits` (1..16) bits per cell, so it decodes within
    1 / (2 (2**bits - 1)); both go into one zlib stream, probs first.
    """
    p = _to_numpy(probs).astype(np.float64)
    if p.ndim != 3:
        raise ValueError(f"probs must have shape (h, S, S), got {p.shape}")
    _dims(p.shape, "h, rows, cols", "forecast")
    if isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or not 1 <= bits <= 16:
        raise ValueError(f"bits must be an int in [1, 16], got {bits!r}")
    raw = _quantise_unit(p, bits, "probs")
    if uncertainty is not None:
        u = _to_numpy(uncertainty).astype(np.float64)
        if u.shape != p.shape:
            raise ValueError(f"uncertainty shape {u.shape} differs from probs shape {p.shape}")
        raw += _quantise_unit(u, bits, "uncertainty")
    meta = _FORECAST_META.pack(*p.shape, int(bits), uncertainty is not None)
    payload = zlib.compress(raw, ZLIB_LEVEL)
    return _pack_header("forecast", pose, sender, step, stamp) + meta + payload


def decode_forecast(data: bytes) -> tuple[Header, np.ndarray, np.ndarray | None]:
    """(header, probs (h, S, S) float32, uncertainty (h, S, S) float32 or None)."""
    header, (h, rows, cols, bits, has_u), blob = _open(data, "forecast", _FORECAST_META)
    if not 1 <= bits <= 16 or has_u > 1 or min(h, rows, cols) < 1:
        raise ValueError(f"corrupt forecast sizes: {(h, rows, cols)}, bits {bits}, flag {has_u}")
    dtype = np.dtype("u1" if bits <= 8 else "<u2")
    shape = (1 + has_u, h, rows, cols)
    raw = _inflate(blob, math.prod(shape) * dtype.itemsize, "forecast")
    maps = (np.frombuffer(raw, dtype=dtype).reshape(shape) / (2**bits - 1)).astype(np.float32)
    return header, maps[0], (maps[1] if has_u else None)


def encode_features(
    features: Any,
    pose: Any,
    sender: int,
    step: int,
    stamp: float,
    dtype: str = "float16",
) -> bytes:
    """Middle-fusion message: encoded features (C, H, W), sent as float16 (or float32) + zlib.

    Non-finite features, or finite ones beyond float16's range (|x| > 65504), raise ValueError.
    """
    f = _to_numpy(features)
    if f.ndim != 3:
        raise ValueError(f"features must have shape (C, H, W), got {f.shape}")
    _dims(f.shape, "C, H, W", "features")
    if dtype not in _FEATURE_DTYPES:
        raise ValueError(f"dtype must be one of {sorted(_FEATURE_DTYPES)}, got {dtype!r}")
    if not np.all(np.isfinite(f)):
        raise ValueError("features must be finite")
    with np.errstate(over="ignore"):
        wire = f.astype(np.dtype(dtype).newbyteorder("<"))
    if not np.all(np.isfinite(wire)):
        raise ValueError(f"features overflow {dtype} (largest |x| = {np.max(np.abs(f)):.4g})")
    meta = _FEATURES_META.pack(*f.shape, _FEATURE_DTYPES[dtype])
    payload = zlib.compress(wire.tobytes(), ZLIB_LEVEL)
    return _pack_header("features", pose, sender, step, stamp) + meta + payload


def decode_features(data: bytes) -> tuple[Header, np.ndarray]:
    """(header, features (C, H, W) float32) of a middle-fusion message."""
    header, (c, h, w, code), blob = _open(data, "features", _FEATURES_META)
    if code not in _FEATURE_DTYPE_NAMES or min(c, h, w) < 1:
        raise ValueError(f"corrupt features sizes: {(c, h, w)}, dtype code {code}")
    dtype = np.dtype(_FEATURE_DTYPE_NAMES[code]).newbyteorder("<")
    raw = _inflate(blob, c * h * w * dtype.itemsize, "features")
    return header, np.frombuffer(raw, dtype=dtype).reshape(c, h, w).astype(np.float32)


_DECODERS = {"scan": decode_scan, "forecast": decode_forecast, "features": decode_features}


def decode(data: bytes) -> tuple:
    """Decode a message of any kind: the tuple its kind's decoder returns (header first)."""
    return _DECODERS[decode_header(data).kind](data)


def bandwidth(messages: Sequence[bytes], duration_s: float) -> float:
    """MB/s (1 MB = 1e6 bytes) that one robot sending `messages` over `duration_s` uses."""
    duration_s = float(duration_s)
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s must be finite and > 0, got {duration_s}")
    return sum(len(m) for m in messages) / duration_s / 1e6


def measure_bandwidth(
    kind: str,
    frames: Any,
    rate_hz: float = 10.0,
    *,
    poses: Any = None,
    sender: int = 0,
    uncertainty: Any = None,
    **kw: Any,
) -> dict[str, float]:
    """Encode one robot's frames at `rate_hz` and measure the bytes it sends.

    kind is "scan" / "forecast" / "features" (or the fusion mode "early" / "late" / "middle");
    frames is (T, B) scans, (T, h, S, S) forecasts or (T, C, H, W) features; poses (T, 3)
    defaults to zeros; uncertainty (T, h, S, S) goes with forecasts; `kw` goes to the encoder
    (max_range, quantum, bits, dtype). Frame t is sent at step t, stamp t / rate_hz.
    Returns {"bytes_per_message_mean", "MB_per_s"}.
    """
    kind = _FUSION_KINDS.get(kind, kind)
    if kind not in KINDS:
        names = sorted(KINDS) + sorted(_FUSION_KINDS)
        raise ValueError(f"kind must be one of {names}, got {kind!r}")
    rate_hz = float(rate_hz)
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be finite and > 0, got {rate_hz}")
    x = _to_numpy(frames)
    if x.ndim < 2 or len(x) == 0:
        raise ValueError(f"frames must have shape (T, ...) with T >= 1, got {x.shape}")
    t_count = len(x)
    p = np.zeros((t_count, 3)) if poses is None else _to_numpy(poses)
    if p.shape != (t_count, 3):
        raise ValueError(f"poses must have shape ({t_count}, 3), got {p.shape}")
    u = None if uncertainty is None else _to_numpy(uncertainty)
    if u is not None and (kind != "forecast" or len(u) != t_count):
        raise ValueError(f"uncertainty goes only with forecasts, one per frame ({t_count})")
    encoder = {"scan": encode_scan, "forecast": encode_forecast, "features": encode_features}[kind]
    extra = [{} if u is None else {"uncertainty": u[t]} for t in range(t_count)]
    messages = [
        encoder(x[t], p[t], sender, t, t / rate_hz, **kw, **extra[t]) for t in range(t_count)
    ]
    return {
        "bytes_per_message_mean": sum(len(m) for m in messages) / t_count,
        "MB_per_s": bandwidth(messages, t_count / rate_hz),
    }
