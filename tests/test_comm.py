"""Tests for coopuq.comm: round trips, determinism, corrupt messages, measured bandwidth."""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np
import pytest

from coopuq.comm import (
    Header,
    bandwidth,
    decode,
    decode_features,
    decode_forecast,
    decode_header,
    decode_scan,
    encode_features,
    encode_forecast,
    encode_scan,
    measure_bandwidth,
)

BEAMS = 720
MAX_RANGE = 7.0
QUANTUM = 0.01
ROOM = 10.0
HEADER_SIZE = 30
POSE = np.array([5.0, 5.0, 0.3])


def room_ranges(x: float, y: float, theta: float, beams: int = BEAMS) -> np.ndarray:
    """(beams,) float32 ranges from (x, y, theta) to the walls of the [0, 10]² room, worked out
    in closed form: each ray exits through the nearest of the four wall lines ahead of it."""
    angles = theta - math.pi + np.arange(beams) * (2 * math.pi / beams)
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (ROOM - x) / c, np.where(c < 0, -x / c, np.inf))
        ty = np.where(s > 0, (ROOM - y) / s, np.where(s < 0, -y / s, np.inf))
    d = np.minimum(tx, ty)
    return np.where(d >= MAX_RANGE, MAX_RANGE, d).astype(np.float32)


def sparse_forecast(seed: int = 0, h: int = 5, size: int = 64) -> np.ndarray:
    """(h, size, size) mostly-zero forecast: a wall row and two pedestrian blobs that move."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:size, 0:size]
    probs = np.zeros((h, size, size))
    probs[:, 50, 8:56] = 0.95
    for k in range(h):
        for r0, c0 in ((20 + k, 30 - k), (40, 10 + 2 * k)):
            blob = 0.9 * np.exp(-((rows - r0) ** 2 + (cols - c0) ** 2) / 4)
            probs[k] = np.maximum(probs[k], blob)
    probs[probs < 0.02] = 0.0
    return np.clip(probs + (probs > 0) * rng.uniform(-0.02, 0.02, probs.shape), 0.0, 1.0)


def entropy_map(probs: np.ndarray) -> np.ndarray:
    """Binary entropy / ln 2, in [0, 1]."""
    p = np.clip(probs, 1e-12, 1 - 1e-12)
    return np.clip(-(p * np.log2(p) + (1 - p) * np.log2(1 - p)), 0.0, 1.0)


def check_header(header: Header, kind: str, sender: int, step: int, stamp: float) -> None:
    assert header.kind == kind
    assert header.sender == sender and header.step == step and header.stamp == stamp
    assert header.pose.dtype == np.float32
    np.testing.assert_array_equal(header.pose, POSE.astype(np.float32))


# Round trips ---------------------------------------------------------------------------------


def test_scan_round_trip_within_half_quantum_and_max_range_exact() -> None:
    ranges = room_ranges(*POSE)
    miss = ranges >= MAX_RANGE
    assert 0 < miss.sum() < BEAMS  # the corners lie beyond 7 m, the walls within
    header, out = decode_scan(encode_scan(ranges, POSE, sender=3, step=41, stamp=4.1))
    check_header(header, "scan", 3, 41, 4.1)
    assert out.dtype == np.float32 and out.shape == (BEAMS,)
    np.testing.assert_array_equal(out[miss], np.float32(MAX_RANGE))
    assert np.max(np.abs(out[~miss] - ranges[~miss])) <= QUANTUM / 2 + 1e-6
    assert np.all(out[~miss] < MAX_RANGE)


def test_scan_no_hit_beyond_max_range_and_hits_just_below_it() -> None:
    ranges = np.array([0.0, 0.004, 3.14159, 6.996, 6.9999, 7.0, 9.5, np.inf], dtype=np.float32)
    _, out = decode_scan(encode_scan(ranges, POSE, 0, 0, 0.0))
    np.testing.assert_array_equal(out[5:], np.float32(MAX_RANGE))
    hits = out[:5]
    assert np.all(hits < MAX_RANGE)  # a hit that rounds up to 7 m stays a hit
    assert np.max(np.abs(hits - ranges[:5])) <= QUANTUM / 2 + 1e-6


@pytest.mark.parametrize(("max_range", "quantum"), [(7.0, 0.001), (30.0, 0.05), (1.0, 0.25)])
def test_scan_other_quanta(max_range: float, quantum: float) -> None:
    ranges = np.random.default_rng(1).uniform(0, max_range * 1.2, 500).astype(np.float32)
    msg = encode_scan(ranges, POSE, 1, 2, 0.2, max_range=max_range, quantum=quantum)
    _, out = decode_scan(msg)
    hit = ranges < max_range
    assert np.max(np.abs(out[hit] - ranges[hit])) <= quantum / 2 + 1e-5
    np.testing.assert_array_equal(out[~hit], np.float32(max_range))


@pytest.mark.parametrize("bits", [8, 4, 12])
@pytest.mark.parametrize("with_uncertainty", [False, True])
def test_forecast_round_trip(bits: int, with_uncertainty: bool) -> None:
    rng = np.random.default_rng(bits)
    probs = rng.uniform(0, 1, (5, 64, 64))
    probs[0, 0, :2] = [0.0, 1.0]
    unc = entropy_map(probs) if with_uncertainty else None
    msg = encode_forecast(probs, POSE, 2, 7, 0.7, uncertainty=unc, bits=bits)
    header, p_out, u_out = decode_forecast(msg)
    check_header(header, "forecast", 2, 7, 0.7)
    tol = 1 / (2 * (2**bits - 1)) + 1e-7
    assert p_out.dtype == np.float32 and p_out.shape == probs.shape
    assert np.max(np.abs(p_out - probs)) <= tol
    assert p_out[0, 0, 0] == 0.0 and p_out[0, 0, 1] == 1.0
    if with_uncertainty:
        assert u_out is not None and u_out.dtype == np.float32
        assert np.max(np.abs(u_out - unc)) <= tol
    else:
        assert u_out is None


@pytest.mark.parametrize("dtype", ["float16", "float32"])
def test_features_round_trip(dtype: str) -> None:
    feats = np.random.default_rng(2).normal(0, 3, (32, 16, 16)).astype(np.float32)
    feats[0, 0, :3] = [0.0, 1e-6, -60000.0]
    header, out = decode_features(encode_features(feats, POSE, 4, 9, 0.9, dtype=dtype))
    check_header(header, "features", 4, 9, 0.9)
    assert out.dtype == np.float32 and out.shape == feats.shape
    np.testing.assert_array_equal(out, feats.astype(dtype).astype(np.float32))
    if dtype == "float16":  # round to nearest: half an ulp, 2**-11 relative (normal range)
        np.testing.assert_allclose(out, feats, rtol=2**-11, atol=2**-25)


def test_torch_tensors_accepted() -> None:
    torch = pytest.importorskip("torch")
    ranges = torch.from_numpy(room_ranges(*POSE))
    pose = torch.tensor(POSE)
    assert encode_scan(ranges, pose, 0, 0, 0.0) == encode_scan(ranges.numpy(), POSE, 0, 0, 0.0)
    probs = torch.rand(5, 64, 64, requires_grad=True)
    _, p_out, _ = decode_forecast(encode_forecast(probs, pose, 0, 0, 0.0))
    assert np.max(np.abs(p_out - probs.detach().numpy())) <= 1 / 510 + 1e-7
    feats = torch.randn(8, 4, 4, requires_grad=True)
    _, f_out = decode_features(encode_features(feats, pose, 0, 0, 0.0))
    np.testing.assert_allclose(f_out, feats.detach().numpy(), rtol=2**-11, atol=2**-25)


def test_decode_dispatches_on_kind() -> None:
    messages = {
        "scan": encode_scan(room_ranges(*POSE), POSE, 1, 1, 0.1),
        "forecast": encode_forecast(sparse_forecast(), POSE, 1, 1, 0.1),
        "features": encode_features(np.ones((2, 3, 4)), POSE, 1, 1, 0.1),
    }
    decoders = {"scan": decode_scan, "forecast": decode_forecast, "features": decode_features}
    for kind, msg in messages.items():
        assert decode_header(msg).kind == kind
        got, want = decode(msg), decoders[kind](msg)
        assert got[0].kind == kind and len(got) == len(want)
        for a, b in zip(got[1:], want[1:], strict=True):
            np.testing.assert_array_equal(a, b)


def test_same_input_gives_same_bytes() -> None:
    ranges, probs = room_ranges(*POSE), sparse_forecast()
    feats = np.random.default_rng(3).normal(size=(4, 8, 8))
    assert encode_scan(ranges, POSE, 1, 2, 0.2) == encode_scan(ranges.copy(), POSE, 1, 2, 0.2)
    unc = entropy_map(probs)
    assert encode_forecast(probs, POSE, 1, 2, 0.2, unc) == encode_forecast(
        probs.copy(), POSE, 1, 2, 0.2, unc.copy()
    )
    assert encode_features(feats, POSE, 1, 2, 0.2) == encode_features(feats, POSE, 1, 2, 0.2)


# Corrupt and invalid messages ----------------------------------------------------------------


@pytest.fixture
def scan_msg() -> bytes:
    return encode_scan(room_ranges(*POSE), POSE, 1, 2, 0.2)


@pytest.mark.parametrize("keep", [0, 1, 5, HEADER_SIZE - 1, HEADER_SIZE, HEADER_SIZE + 19])
def test_truncated_header_or_sizes(scan_msg: bytes, keep: int) -> None:
    with pytest.raises(ValueError, match="truncated"):
        decode(scan_msg[:keep])


@pytest.mark.parametrize("cut", [1, 4, 50])
def test_truncated_payload(scan_msg: bytes, cut: int) -> None:
    with pytest.raises(ValueError, match="truncated|zlib"):
        decode_scan(scan_msg[:-cut])


def test_bad_magic_version_kind(scan_msg: bytes) -> None:
    with pytest.raises(ValueError, match="bad magic"):
        decode(b"XY" + scan_msg[2:])
    with pytest.raises(ValueError, match="unsupported version 9"):
        decode(scan_msg[:2] + bytes([9]) + scan_msg[3:])
    with pytest.raises(ValueError, match="unknown message kind code 7"):
        decode(scan_msg[:3] + bytes([7]) + scan_msg[4:])


def test_wrong_kind_for_decoder(scan_msg: bytes) -> None:
    with pytest.raises(ValueError, match="wrong message kind: expected 'forecast', got 'scan'"):
        decode_forecast(scan_msg)
    feats = encode_features(np.ones((1, 2, 2)), POSE, 0, 0, 0.0)
    with pytest.raises(ValueError, match="expected 'scan', got 'features'"):
        decode_scan(feats)


def test_flipped_payload_byte_is_a_zlib_error(scan_msg: bytes) -> None:
    broken = bytearray(scan_msg)
    broken[-1] ^= 0xFF  # inside the stream's Adler-32 checksum
    with pytest.raises(ValueError, match="corrupt scan payload: zlib error"):
        decode(bytes(broken))
    start = HEADER_SIZE + 20  # header + scan sizes: the zlib stream starts here
    for i in range(start, len(scan_msg)):  # no single flipped byte gets through
        broken = bytearray(scan_msg)
        broken[i] ^= 0x10
        with pytest.raises(ValueError, match="zlib|length|truncated|trailing"):
            decode(bytes(broken))


def test_wrong_length_and_trailing_bytes(scan_msg: bytes) -> None:
    header = scan_msg[:HEADER_SIZE]
    codes = np.zeros(BEAMS, dtype="<u2").tobytes()
    forged = header + struct.pack("<Idd", BEAMS - 1, MAX_RANGE, QUANTUM) + zlib.compress(codes)
    with pytest.raises(ValueError, match="wrong-length scan payload"):
        decode(forged)
    forged = header + struct.pack("<Idd", BEAMS + 1, MAX_RANGE, QUANTUM) + zlib.compress(codes)
    with pytest.raises(ValueError, match="wrong-length scan payload: 1440 bytes, expected 1442"):
        decode(forged)
    with pytest.raises(ValueError, match="3 trailing bytes"):
        decode(scan_msg + b"abc")
    forged = bytearray(encode_forecast(sparse_forecast(), POSE, 0, 0, 0.0))
    forged[HEADER_SIZE + 7] = 1  # claims an uncertainty map that is not there
    with pytest.raises(ValueError, match="wrong-length forecast payload"):
        decode(bytes(forged))


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: encode_scan(np.array([1.0, np.nan]), POSE, 0, 0, 0.0), "NaN"),
        (lambda: encode_scan(np.array([-0.1]), POSE, 0, 0, 0.0), ">= 0"),
        (lambda: encode_scan(np.ones((2, 3)), POSE, 0, 0, 0.0), r"shape \(B,\)"),
        (lambda: encode_scan(np.ones(3), POSE, 0, 0, 0.0, quantum=1e-5), "uint16"),
        (lambda: encode_scan(np.ones(3), POSE[:2], 0, 0, 0.0), r"pose must have shape \(3,\)"),
        (lambda: encode_scan(np.ones(3), POSE, 70000, 0, 0.0), "sender"),
        (lambda: encode_scan(np.ones(3), POSE, 0, -1, 0.0), "step"),
        (lambda: encode_scan(np.ones(3), POSE, 0, 0, math.nan), "stamp"),
        (lambda: encode_forecast(np.full((1, 2, 2), 1.5), POSE, 0, 0, 0.0), r"\[0, 1\]"),
        (lambda: encode_forecast(np.ones((2, 2)), POSE, 0, 0, 0.0), "shape"),
        (lambda: encode_forecast(np.ones((1, 2, 2)), POSE, 0, 0, 0.0, np.ones((1, 2, 3))), "shape"),
        (lambda: encode_forecast(np.ones((1, 2, 2)), POSE, 0, 0, 0.0, bits=17), "bits"),
        (lambda: encode_features(np.full((1, 1, 1), 7e4), POSE, 0, 0, 0.0), "overflow float16"),
        (lambda: encode_features(np.full((1, 1, 1), np.inf), POSE, 0, 0, 0.0), "finite"),
        (lambda: encode_features(np.ones((1, 1, 1)), POSE, 0, 0, 0.0, dtype="int8"), "dtype"),
    ],
)
def test_invalid_inputs_raise(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


# Bandwidth -----------------------------------------------------------------------------------


def test_bandwidth_by_hand() -> None:
    assert bandwidth([b"\0" * 1000] * 10, 1.0) == pytest.approx(0.01)
    assert bandwidth([b"\0" * 500] * 4, 2.0) == pytest.approx(0.001)
    assert bandwidth([], 1.0) == 0.0
    with pytest.raises(ValueError, match="duration_s"):
        bandwidth([b"x"], 0.0)


def test_measure_bandwidth_matches_the_messages() -> None:
    poses = np.array([[3.0 + 0.1 * t, 4.0, 0.05 * t] for t in range(10)])
    scans = np.stack([room_ranges(*p) for p in poses])
    got = measure_bandwidth("early", scans, rate_hz=10.0, poses=poses, sender=2)
    sizes = [len(encode_scan(scans[t], poses[t], 2, t, t / 10)) for t in range(10)]
    assert got["bytes_per_message_mean"] == pytest.approx(np.mean(sizes))
    assert got["MB_per_s"] == pytest.approx(np.mean(sizes) * 10 / 1e6)
    assert measure_bandwidth("scan", scans, poses=poses, sender=2) == got
    half_rate = measure_bandwidth("scan", scans, rate_hz=5.0, poses=poses, sender=2)
    assert half_rate["MB_per_s"] == pytest.approx(got["MB_per_s"] / 2)
    with pytest.raises(ValueError, match="kind"):
        measure_bandwidth("raw", scans)
    with pytest.raises(ValueError, match="poses"):
        measure_bandwidth("scan", scans, poses=poses[:3])


def test_room_scan_fits_the_papers_early_fusion_bandwidth() -> None:
    # Table I: 0.02 MB/s per robot at 10 Hz, i.e. 2,000 bytes per message.
    assert len(encode_scan(room_ranges(*POSE), POSE, 0, 0, 0.0)) < 2000
    poses = np.array([[2.5 + 0.05 * t, 5.0 + 0.02 * t, 0.1 * t] for t in range(20)])
    scans = np.stack([room_ranges(*p) for p in poses])
    got = measure_bandwidth("early", scans, rate_hz=10.0, poses=poses)
    assert got["bytes_per_message_mean"] < 2000 and got["MB_per_s"] < 0.02


def test_sparse_forecast_fits_the_papers_late_fusion_bandwidth() -> None:
    # Table I: 0.39 MB/s per robot at 10 Hz, i.e. 39,000 bytes per message.
    probs = sparse_forecast()
    assert (probs == 0).mean() > 0.9
    assert len(encode_forecast(probs, POSE, 0, 0, 0.0)) < 39_000
    frames = np.stack([sparse_forecast(seed) for seed in range(10)])
    for unc in (None, entropy_map(frames)):
        got = measure_bandwidth("late", frames, rate_hz=10.0, uncertainty=unc)
        assert got["bytes_per_message_mean"] < 39_000 and got["MB_per_s"] < 0.39
