"""`--model` belongs to a `--detector`: alone, it is one line and nothing starts."""

from __future__ import annotations

from pathlib import Path

from tests.cli import assert_clean_error, slipkit
from tests.maneuvers.test_run_cli import PLAN


def test_a_model_without_a_detector_is_one_line(tmp_path: Path) -> None:
    model = tmp_path / "m.npz"
    model.write_bytes(b"")
    line = assert_clean_error(slipkit("record", str(tmp_path), "--sim", "--model", str(model)), "--model")
    assert "give --detector too" in line
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]
    plan = tmp_path / "plan.toml"
    plan.write_text(PLAN)
    assert_clean_error(
        slipkit("run", str(plan), "--sim", "--dry-run", "--model", str(model)), "give --detector"
    )
