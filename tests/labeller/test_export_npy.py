"""NpyStreamWriter: rows streamed into a .npy file that numpy loads as declared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from labeller.export_npy import NpyStreamWriter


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
