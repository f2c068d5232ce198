"""The npy writers: rows streamed into .npy files that numpy loads as declared; covered rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labeller.export_npy import NpyAppendWriter, NpyStreamWriter, covered_rows


def test_batches_including_empty_ones_load_back(tmp_path: Path) -> None:
    path = tmp_path / "x.npy"
    rows = np.arange(5 * 3 * 2, dtype=np.float32).reshape(5, 3, 2)
    with NpyStreamWriter(path, (5, 3, 2), np.float32) as w:
        w.write(rows[:0])  # a trial without windows
        w.write(rows[:2])
        w.write(np.zeros((0, 3, 2), dtype=np.float32))
        w.write(rows[2:])
    np.testing.assert_array_equal(np.load(path), rows)


def test_a_batch_that_does_not_fit_is_refused(tmp_path: Path) -> None:
    with NpyStreamWriter(tmp_path / "x.npy", (2, 3), np.float32) as w:
        with pytest.raises(ValueError, match="fit"):
            w.write(np.zeros((3, 3), dtype=np.float32))
        w.write(np.ones((2, 3), dtype=np.float32))
    np.testing.assert_array_equal(np.load(tmp_path / "x.npy"), np.ones((2, 3)))


def test_the_append_writer_rewrites_its_header_with_the_row_count(tmp_path: Path) -> None:
    rows = np.arange(7 * 6, dtype=np.float32).reshape(7, 6)
    with NpyAppendWriter(tmp_path / "x.npy", (6,), np.float32) as writer:
        assert writer.write(rows[:0]) == 0
        assert writer.write(rows[:3]) == 0
        assert writer.write(rows[3:]) == 3
    loaded = np.load(tmp_path / "x.npy")
    np.testing.assert_array_equal(loaded, rows)
    with NpyAppendWriter(tmp_path / "empty.npy", (6,), np.float32):
        pass
    assert np.load(tmp_path / "empty.npy").shape == (0, 6)


def test_covered_rows_are_the_union_of_the_windows() -> None:
    ends = np.array([4, 5, 12], dtype=np.int64)
    expected = np.zeros(15, dtype=np.bool_)
    for end in ends:
        expected[end - 2 : end + 1] = True
    np.testing.assert_array_equal(covered_rows(ends, 3, 15), expected)
