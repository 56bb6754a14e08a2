"""A sensor clock that jumps (forward or back) splits an import into episodes, never invents data.

Issue 7, must fix 4: stamps jumping by 1e6 s mid-bag OOM-killed the importer (1e7 ticks);
a 1e3 s jump produced 10,051 samples by repeating one scan 10,000 times, which verify
accepted.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopuq.data.inspect import verify
from coopuq.data.resample import resample_beams, resample_times, split_at_gaps
from coopuq.data.schema import BeamLayout
from coopuq.sim.lidar import beam_angles
from tests.import_helpers import assert_one_line_error, episodes, listing, run_import
from tests.recording_factory import PERIOD, T0, Scan, recording, write

LAYOUT = BeamLayout(beam_angles(720), 7.0)
SECOND = 10**9


def _expected(rec, rows) -> np.ndarray:
    """The dataset scans (len(rows), 720) of the recording's scans `rows`, one tick each."""
    s: Scan = rec.scans[0]
    ranges = np.stack([rec.scans[k].ranges for k in rows])
    # LaserScan carries its angles and limits as float32.
    fields = (float(np.float32(v)) for v in (s.angle_min, s.angle_increment, s.range_min))
    return resample_beams(ranges, *fields, float(np.float32(s.range_max)), LAYOUT)


def _stamps(n: int) -> np.ndarray:
    return T0 + PERIOD * np.arange(n)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
@pytest.mark.parametrize("jump", [1e6, 1e3])
def test_a_clock_jump_forward_splits_the_recording(tmp_path, capsys, kind, jump) -> None:
    stamps = _stamps(120)
    stamps[60:] += int(jump * SECOND)
    rec = recording(120, stamps)
    path = write(rec, tmp_path / f"jump.{'bag' if kind == 'ros1' else 'mcap'}", kind)
    out = tmp_path / "out"
    rc, stdout, err = run_import(capsys, path, out, "--static")
    assert rc == 0, err
    assert "imported 2 episode(s), 102 samples" in stdout  # 2 x (60 - 10 + 1), not 10,051
    assert "split into 2 episode(s) at 1 break(s)" in err
    assert f"{jump:+.3g} s before scan 61 of 120" in err
    eps = episodes(out)
    assert [ep.num_steps for ep in eps] == [60, 60]
    # Every scan appears exactly once, in order: nothing repeated across the jump.
    np.testing.assert_array_equal(eps[0].scans[:, 0], _expected(rec, range(60)))
    np.testing.assert_array_equal(eps[1].scans[:, 0], _expected(rec, range(60, 120)))
    assert verify(out) == []


def test_a_clock_jump_back_starts_a_new_episode_instead_of_interleaving(tmp_path, capsys):
    # The second half's stamps overlap the first's (back by 3 s): sorting by stamp, as the
    # importer used to, alternated scans taken 3 s apart.
    stamps = _stamps(120)
    stamps[60:] -= 3 * SECOND
    rec = recording(120, stamps)
    out = tmp_path / "out"
    rc, _, err = run_import(capsys, write(rec, tmp_path / "back.bag"), out, "--static")
    assert rc == 0, err
    # Scan 61's stamp moved back 3 s, which puts it 2.9 s before scan 60's.
    assert "-2.9 s before scan 61" in err and "split into 2 episode(s)" in err
    eps = episodes(out)
    np.testing.assert_array_equal(eps[0].scans[:, 0], _expected(rec, range(60)))
    np.testing.assert_array_equal(eps[1].scans[:, 0], _expected(rec, range(60, 120)))
    assert verify(out) == []


def test_messages_slightly_out_of_order_stay_one_episode(tmp_path, capsys) -> None:
    stamps = _stamps(30)
    stamps[11] = stamps[10] - PERIOD // 2  # scan 11 (0-based) was received after scan 10
    rec = recording(30, stamps)
    out = tmp_path / "out"
    rc, _, err = run_import(capsys, write(rec, tmp_path / "swap.bag"), out, "--static")
    assert rc == 0 and "warning" not in err, err
    (ep,) = episodes(out)
    # Sorted back into stamp order: scan 11 (0.95 s) comes before scan 10 (1.0 s), and every
    # scan fills one tick (issue 19: the ticks at 1.0 and 1.1 s both took scan 10 before).
    order = [*range(10), 11, 10, *range(12, 30)]
    np.testing.assert_array_equal(ep.scans[:, 0], _expected(rec, order))


def test_max_gap_sets_what_counts_as_a_gap(tmp_path, capsys) -> None:
    stamps = _stamps(40)
    stamps[20:] += 15 * PERIOD  # 1.6 s between scans 20 and 21
    path = write(recording(40, stamps), tmp_path / "gap.bag")
    rc, stdout, err = run_import(capsys, path, tmp_path / "default", "--static")
    assert rc == 0 and "imported 2 episode(s)" in stdout and "+1.6 s before scan 21" in err
    rc, stdout, err = run_import(capsys, path, tmp_path / "lenient", "--static", "--max-gap", "2")
    # not a break in the clock, but no scan is held over the gap's 15 ticks (issue 19): they
    # stay gaps, between two episodes of the 20 ticks on each side that have scans
    assert rc == 0 and "imported 2 episode(s)" in stdout and "break" not in err
    assert "15 of 55 10 Hz ticks have no scan of their own and were left as gaps" in err
    assert [ep.num_steps for ep in episodes(tmp_path / "lenient")] == [20, 20]
    assert verify(tmp_path / "lenient") == []


def test_scans_far_apart_are_not_repeated_over_the_ticks_between_them(tmp_path, capsys):
    """40 scans 0.9 s apart under --max-gap 1.0: each fills its own tick, nothing is repeated
    (the attack found 312 repeated samples), so there is no window to import."""
    stamps = T0 + 9 * PERIOD * np.arange(40)
    path = write(recording(40, stamps), tmp_path / "sparse.bag")
    rc, _, err = run_import(capsys, path, tmp_path / "out", "--static", "--max-gap", "1.0")
    assert rc == 2 and "Traceback" not in err
    assert "no stretch of 10 ticks" in err and not (tmp_path / "out").exists()


def test_a_stretch_too_short_for_a_window_is_left_out(tmp_path, capsys) -> None:
    stamps = _stamps(36)
    stamps[30:] += 100 * SECOND
    path = write(recording(36, stamps), tmp_path / "tail.bag")
    rc, stdout, err = run_import(capsys, path, tmp_path / "out", "--static")
    assert rc == 0 and "imported 1 episode(s), 21 samples" in stdout
    assert "1 stretch(es) shorter than one window (10 ticks) left out" in err
    assert [ep.num_steps for ep in episodes(tmp_path / "out")] == [30]


def test_a_recording_with_no_stretch_long_enough_is_refused(tmp_path, capsys) -> None:
    stamps = _stamps(16)
    stamps[8:] += 50 * SECOND
    out = tmp_path / "out"
    rc, _, err = run_import(capsys, write(recording(16, stamps), tmp_path / "s.bag"), out)
    assert_one_line_error(rc, err, "s.bag", "/scan", "no stretch of 10 ticks")
    assert listing(tmp_path) == ["s.bag"]


# --- the resampling functions ----------------------------------------------------------------


def test_resample_times_puts_no_tick_across_a_gap() -> None:
    stamps = np.concatenate([np.arange(10) * 0.1, 1e6 + np.arange(10) * 0.1])
    with pytest.raises(ValueError, match=r"gap of 999999 s .* > max_gap 1 s"):
        resample_times(stamps)
    with pytest.raises(ValueError, match="gap of 1000 s"):
        resample_times(np.array([0.0, 1000.0]), max_gap=10.0)
    ticks, index = resample_times(np.array([0.0, 0.1, 0.95, 1.0]), max_gap=1.0)
    assert len(ticks) == 11 and index.tolist() == [0, *[1] * 9, 3]
    # Lifting the limit on purpose still works (and shows what it costs).
    ticks, index = resample_times(np.array([0.0, 1000.0]), max_gap=math.inf)
    assert len(ticks) == 10001 and np.sum(index == 0) == 10000
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ValueError, match="max_gap must be > 0"):
            resample_times(np.array([0.0, 0.1]), max_gap=bad)


def test_resample_times_tick_count_is_bounded_by_the_gap_limit() -> None:
    rng = np.random.default_rng(0)
    stamps = np.cumsum(rng.uniform(0.0, 0.5, 200))
    ticks, index = resample_times(stamps, rate_hz=10.0, max_gap=0.5)
    assert len(ticks) <= len(stamps) * 0.5 * 10 + 1
    assert np.all(stamps[index] <= ticks + 1e-6) and np.all(ticks - stamps[index] <= 0.5 + 1e-9)


def test_split_at_gaps_by_hand() -> None:
    s = np.array([0.0, 0.1, 0.2, 5.0, 5.1, 4.95, 5.2, 2.0, 2.1, 2.2, 2.2])
    pieces, gaps = split_at_gaps(s, max_gap=1.0, max_back=0.1)
    # 5.0 is a gap forward; 4.95 is 0.15 back from 5.1 (> 0.1): a jump back; 2.0 too.
    assert [p.tolist() for p in pieces] == [[0, 1, 2], [3, 4], [5, 6], [7, 8, 9, 10]]
    assert [(g.index, g.before, g.after) for g in gaps] == [
        (3, 0.2, 5.0),
        (5, 5.1, 4.95),
        (7, 5.2, 2.0),
    ]
    assert [round(g.jump, 6) for g in gaps] == [4.8, -0.15, -3.2]
    # A step back within max_back is delivery order: sorted into place, same stretch.
    pieces, gaps = split_at_gaps(np.array([0.0, 0.2, 0.15, 0.3]), max_gap=1.0, max_back=0.1)
    assert [p.tolist() for p in pieces] == [[0, 2, 1, 3]] and gaps == []
    # The running latest stamp decides, not the previous one: 0.95 -> 1.9 is within 1 s.
    pieces, _ = split_at_gaps(np.array([0.0, 0.95, 0.9, 1.9]), max_gap=1.0, max_back=0.1)
    assert len(pieces) == 1
    assert split_at_gaps(np.zeros(0)) == ([], [])
    pieces, gaps = split_at_gaps(np.array([7.0]))
    assert [p.tolist() for p in pieces] == [[0]] and gaps == []
    with pytest.raises(ValueError, match="finite"):
        split_at_gaps(np.array([0.0, math.nan]))


def test_split_stretches_never_hold_a_gap() -> None:
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = np.cumsum(rng.choice([0.1, 0.1, 0.3, -0.05, -0.4, 2.0, 1e6], size=60))
        pieces, gaps = split_at_gaps(s, max_gap=1.0, max_back=0.1)
        assert sorted(np.concatenate(pieces).tolist()) == list(range(60))
        assert len(gaps) == len(pieces) - 1
        for p in pieces:
            assert np.all(np.diff(s[p]) >= 0) and np.all(np.diff(s[p]) <= 1.0)
            resample_times(s[p], max_gap=1.0)  # never raises on a stretch
