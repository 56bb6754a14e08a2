"""Fuzzing `coopuq-dataset import` with damaged recordings (hypothesis, bounded, reproducible).

Whatever the recording, an import ends in success (and a dataset `verify` accepts) or in one
`error:` line with status 2 and nothing written: never a traceback, a hang or an invalid
dataset. Recordings are made in the test (a small ROS 1 bag and MCAP file), then mutated at
the message level (stamps, angles, limits, ranges, odometry) or the byte level (truncation,
flipped bytes); the real fixtures are byte-mutated too where present.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import io
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from coopuq.data.cli import main
from coopuq.data.inspect import verify
from tests.conftest import REAL_FIXTURES
from tests.recording_factory import PERIOD, T0, recording, write
from tests.time_limit import time_limit

SECONDS_PER_IMPORT = 60  # a hang guard, far above any import here
FUZZ = settings(
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _time_bound(seconds: float):
    return time_limit(seconds, "import")


def assert_clean_import(recording_path: Path, *args: str) -> int:
    """Import into a fresh directory; assert it ended cleanly; return the exit status."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        stdout, stderr = io.StringIO(), io.StringIO()
        with (
            contextlib.redirect_stdout(stdout),
            contextlib.redirect_stderr(stderr),
            warnings.catch_warnings(),
            _time_bound(SECONDS_PER_IMPORT),
        ):
            warnings.simplefilter("always")
            rc = main(["import", str(recording_path), "--out", str(out), *args])
        err = stderr.getvalue()
        assert rc in (0, 2), err
        assert "Traceback" not in err, err
        assert len([line for line in err.splitlines() if "error:" in line]) == (rc == 2), err
        if rc == 0:
            assert verify(out) == [], err
        else:
            assert not out.exists() and list(Path(tmp).iterdir()) == [], err
        return rc


# --- message-level mutations -----------------------------------------------------------------

ODD_FLOATS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e-30, 1e30, 3.4e38]),
    st.floats(-10.0, 10.0),
    st.floats(allow_nan=True, allow_infinity=True, width=32),
)
FIELDS = ("angle_min", "angle_increment", "range_min", "range_max")
MAX_NS = (2**31 - 1) * 10**9


@st.composite
def stamp_mutation(draw) -> int:
    """A new header stamp (ns) for one message, relative to its receive time or anywhere."""
    return draw(
        st.one_of(
            st.sampled_from([0, 10**6 * 10**9, -(10**3) * 10**9, 3 * 10**9, -PERIOD // 2]).map(
                lambda d: ("offset", d)
            ),
            st.integers(0, MAX_NS).map(lambda v: ("absolute", v)),
        )
    )


@st.composite
def mutated_recording(draw):
    n = draw(st.integers(1, 30))
    rec = recording(n, odometry=draw(st.booleans()))
    for _ in range(draw(st.integers(0, 4))):
        k = draw(st.integers(0, n - 1))
        s = rec.scans[k]
        what = draw(st.sampled_from(["stamp", "stamps-after", "field", "all-field", "ranges"]))
        if what in ("stamp", "stamps-after"):
            how, value = draw(stamp_mutation())
            for j in range(k, n) if what == "stamps-after" else [k]:
                t = rec.scans[j]
                new = t.stamp_ns + value if how == "offset" else value
                rec.scans[j] = dataclasses.replace(t, stamp_ns=int(np.clip(new, 0, MAX_NS)))
        elif what in ("field", "all-field"):
            name, value = draw(st.sampled_from(FIELDS)), draw(ODD_FLOATS)
            for j in range(n) if what == "all-field" else [k]:
                rec.scans[j] = dataclasses.replace(rec.scans[j], **{name: value})
        else:
            ranges = s.ranges.copy()
            cut = draw(st.integers(0, len(ranges)))
            idx = draw(st.lists(st.integers(0, len(ranges) - 1), max_size=20)) if cut else []
            ranges[idx] = draw(ODD_FLOATS)
            if draw(st.booleans()):
                ranges = ranges[:cut]
            rec.scans[k] = dataclasses.replace(s, ranges=ranges)
    if rec.odometry and draw(st.booleans()):
        k = draw(st.integers(0, len(rec.odometry) - 1))
        ns, x, y, yaw = rec.odometry[k]
        rec.odometry[k] = (ns, draw(ODD_FLOATS), y, draw(ODD_FLOATS))
    return rec


@pytest.mark.parametrize(("kind", "examples"), [("ros1", 15), ("mcap", 10)])
def test_fuzz_message_fields(tmp_path, kind, examples) -> None:
    @settings(FUZZ, max_examples=examples)
    @given(rec=mutated_recording(), source=st.sampled_from(["--static", "--scan-matching", "odom"]))
    def run(rec, source) -> None:
        with tempfile.TemporaryDirectory(dir=tmp_path) as tmp:
            path = write(rec, Path(tmp) / ("rec.bag" if kind == "ros1" else "rec.mcap"), kind)
            args = ["--odom", "/odom"] if source == "odom" else [source]
            assert_clean_import(path, *args)

    run()


# --- byte-level mutations --------------------------------------------------------------------


@functools.cache
def _synthetic_bytes(kind: str) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        stamps = T0 + PERIOD * np.arange(30)
        path = write(recording(30, stamps, odometry=True), Path(tmp) / f"r.{kind}", kind)
        return path.read_bytes()


@st.composite
def damage(draw, size: int) -> tuple[str, list[tuple[int, int]]]:
    """('cut', [(offset, 0)]) or ('flip', [(offset, xor byte), ...]).

    Offsets are drawn as fractions of the file so that they spread over all of it
    (hypothesis favours small integers).
    """
    offset = st.integers(0, 2**16 - 1).map(lambda k: k * size >> 16)
    if draw(st.booleans()):
        return "cut", [(draw(offset), 0)]
    flips = st.tuples(offset, st.integers(1, 255))
    return "flip", draw(st.lists(flips, min_size=1, max_size=8))


def _damaged(data: bytes, how: str, edits: list[tuple[int, int]]) -> bytes:
    if how == "cut":
        return data[: edits[0][0]]
    buf = bytearray(data)
    for offset, xor in edits:
        buf[offset] ^= xor
    return bytes(buf)


@pytest.mark.parametrize("kind", ["bag", "mcap"])
def test_fuzz_truncated_and_flipped_synthetic_recordings(tmp_path, kind) -> None:
    data = _synthetic_bytes("ros1" if kind == "bag" else "mcap")

    @settings(FUZZ, max_examples=25)
    @given(hurt=damage(len(data)), odom=st.booleans())
    def run(hurt, odom) -> None:
        path = tmp_path / f"hurt.{kind}"
        path.write_bytes(_damaged(data, *hurt))
        assert_clean_import(path, *(["--odom", "/odom"] if odom else ["--static"]))

    run()


FIXTURES = [
    "hokuyo_indoor_ros1.bag",
    "hokuyo_indoor_ros2.mcap",
    "safety_scanner_narrow_fov_ros2.mcap",
]


@pytest.mark.skipif(
    not REAL_FIXTURES.is_dir(), reason=f"real fixtures not found at {REAL_FIXTURES}"
)
@pytest.mark.parametrize("name", FIXTURES)
def test_fuzz_truncated_and_flipped_fixtures(tmp_path, name) -> None:
    data = (REAL_FIXTURES / name).read_bytes()

    size = len(data)

    @settings(FUZZ, max_examples=4)
    @given(hurt=damage(size))
    @example(hurt=("cut", [(size // 2, 0)]))  # the middle of the messages
    @example(hurt=("flip", [(size * 3 // 4, 0xFF), (size * 3 // 4 + 1, 0xFF)]))
    @example(hurt=("flip", [(size - 64, 0x10)]))  # the index / summary at the end
    def run(hurt) -> None:
        path = tmp_path / name
        path.write_bytes(_damaged(data, *hurt))
        assert_clean_import(path, "--static")

    run()
