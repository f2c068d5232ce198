"""Windows: labelled by their last sample, never across a gap, a seq jump or a trial boundary."""

from __future__ import annotations

import numpy as np
import polars as pl
from hypothesis import given, settings
from hypothesis import strategies as st

from labeller.config import LabelConfig, WindowConfig
from labeller.samples import label_trial
from labeller.windows import gather, segment_ids, segment_starts, window_ends
from schemas.metadata import RigInfo, TrialInfo
from tests.labeller.conftest import sample_frame, twist

PERIOD = 10_000_000


def test_gaps_seq_jumps_and_backward_stamps_start_segments() -> None:
    # steps in tenths of a period: 1.5 periods is not a gap (exclusive), 1.6 is; then a step back
    stamps = np.array([0, 10, 20, 35, 51, 61, 71, 61, 71, 81], dtype=np.int64) * (PERIOD // 10)
    seq = np.array([0, 1, 2, 3, 4, 5, 6, 7, 9, 10], dtype=np.int64)
    starts = segment_starts(stamps, seq, PERIOD, 1.5)
    assert np.flatnonzero(starts).tolist() == [0, 4, 7, 8]
    assert segment_ids(starts).tolist() == [0, 0, 0, 0, 1, 1, 1, 2, 3, 3]


def test_window_needs_length_rows_in_its_segment_and_a_labelled_end() -> None:
    starts = np.zeros(12, dtype=bool)
    starts[[0, 6]] = True
    labelled = np.ones(12, dtype=bool)
    labelled[9] = False
    assert window_ends(labelled, starts, 4).tolist() == [3, 4, 5, 10, 11]


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(1, 300),
    length=st.integers(1, 40),
    data=st.data(),
)
def test_windows_never_cross_segments(n: int, length: int, data: st.DataObject) -> None:
    starts = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    starts[0] = True
    labelled = np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    ends = window_ends(labelled, starts, length)
    ids = segment_ids(starts)
    eligible = [
        e
        for e in range(n)
        if labelled[e] and e - length + 1 >= 0 and len(set(ids[e - length + 1 : e + 1])) == 1
    ]
    assert ends.tolist() == eligible


def test_gather_returns_the_rows_up_to_each_end() -> None:
    values = np.arange(20, dtype=np.float32).reshape(10, 2)
    windows = gather(values, np.array([2, 9]), 3)
    assert windows.shape == (2, 3, 2)
    np.testing.assert_array_equal(windows[1], values[7:10])


def _trial(frame: pl.DataFrame, window: int) -> tuple[list[int], list[int]]:
    labelled = label_trial(
        frame,
        trial=TrialInfo(trial_id="t"),
        rig=RigInfo(),
        label=LabelConfig(),
        window=WindowConfig(length=window),
    )
    return labelled.window_ends.tolist(), labelled.frame["segment"].to_list()


def test_trial_windows_respect_stamp_gaps_and_seq_jumps() -> None:
    frame = sample_frame(speed=[twist(vx=0.01)] * 30)
    stamps = frame["stamp_ns"].to_numpy().copy()
    stamps[10:] += 2 * PERIOD  # a gap before row 10
    seq = frame["takktile_seq"].to_numpy().copy()
    seq[20:] += 1  # a lost frame before row 20
    frame = frame.with_columns(pl.Series("stamp_ns", stamps), pl.Series("takktile_seq", seq))
    ends, segments = _trial(frame, 5)
    assert ends == [4, 5, 6, 7, 8, 9, 14, 15, 16, 17, 18, 19, 24, 25, 26, 27, 28, 29]
    assert segments[9:11] == [0, 1] and segments[19:21] == [1, 2]


def test_unlabelled_rows_inside_a_window_are_allowed_but_not_at_its_end() -> None:
    frame = sample_frame(speed=[twist()] * 8, force_z=[5, 5, 0, 5, 5, 5, 0, 5])
    ends, _ = _trial(frame, 3)
    assert ends == [3, 4, 5, 7]
