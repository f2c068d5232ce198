"""`slipkit import` and `slipkit export-bag` as a user runs them: output, exit status, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from schemas.trial import TrialReader
from sim.bagbuilder import BagSpec, recording, write_ros1_bag
from tests.cli import assert_clean_error, slipkit


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    rec = recording(1.0)
    return {
        "ok": write_ros1_bag(root / "ok.bag", rec),
        "custom": write_ros1_bag(
            root / "custom.bag",
            rec,
            BagSpec(velocity_topic="/slip_velocity", velocity_type="Twist", pose_topic=None),
        ),
        "novel": write_ros1_bag(root / "novel.bag", rec, BagSpec(velocity_topic=None, pose_topic=None)),
    }


def test_import_then_export(tmp_path: Path, bags: dict[str, Path]) -> None:
    result = slipkit(
        "import",
        str(bags["ok"]),
        str(bags["custom"]),
        "-o",
        str(tmp_path),
        "--surface",
        "sphere",
        "--material",
        "plastic",
        "--map",
        "velocity=/slip_velocity",
        "--map",
        "pose=",
    )
    assert result.code != 0  # ok.bag has no /slip_velocity
    assert_clean_error(result, "--map velocity=/slip_velocity")
    result = slipkit(
        "import",
        str(bags["custom"]),
        "-o",
        str(tmp_path),
        "--surface",
        "sphere",
        "--material",
        "plastic",
        "--map",
        "velocity=/slip_velocity",
    )
    assert result.code == 0, result.err
    assert f"{tmp_path / 'custom.mcap'}: 100 samples" in result.out
    with TrialReader(tmp_path / "custom.mcap") as reader:
        assert reader.trial.surface == "sphere" and reader.trial.surface_radius_m == pytest.approx(0.0381)
        assert reader.trial.material == "plastic"
    out = tmp_path / "bags"
    out.mkdir()
    result = slipkit("export-bag", str(tmp_path / "custom.mcap"), "-o", str(out))
    assert result.code == 0, result.err
    assert (out / "custom" / "metadata.yaml").is_file() and (out / "custom" / "custom.mcap").is_file()


def test_import_errors_are_one_line(tmp_path: Path, bags: dict[str, Path]) -> None:
    assert_clean_error(slipkit("import", str(bags["novel"]), "-o", str(tmp_path)), "has no velocity source")
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + bytes(64))
    assert_clean_error(slipkit("import", str(bad), "-o", str(tmp_path)), "bad.bag: not a readable bag")
    assert_clean_error(
        slipkit("import", str(bags["ok"]), "-o", str(tmp_path), "--map", "speed=/x"), "unknown stream 'speed'"
    )
    assert_clean_error(
        slipkit("export-bag", str(tmp_path / "none.mcap"), "-o", str(tmp_path)), "no such file"
    )
    assert_clean_error(
        slipkit("import", str(bags["ok"]), "-o", str(tmp_path), "-j", "-1"), "--jobs must be >= 0"
    )


def test_several_bags_import_in_worker_processes_by_default(tmp_path: Path, bags: dict[str, Path]) -> None:
    second = tmp_path / "second.bag"
    second.write_bytes(bags["ok"].read_bytes())
    out = tmp_path / "trials"
    out.mkdir()
    result = slipkit("import", str(bags["ok"]), str(second), "-o", str(out))
    assert result.code == 0, result.err
    lines = [line for line in result.out.splitlines() if line.strip()]
    assert lines[0].startswith(f"{out / 'ok.mcap'}: 100 samples")  # in the order given
    assert lines[1].startswith(f"{out / 'second.mcap'}: 100 samples")
    for name in ("ok", "second"):
        with TrialReader(out / f"{name}.mcap") as reader:
            assert reader.trial.source == "imported" and reader.trial.imported_from.endswith(f"{name}.bag")


def test_help_names_the_options() -> None:
    result = slipkit("import", "--help")
    assert result.code == 0
    for option in ("--map", "--trial-per", "--velocity-frame", "--surface", "--material", "--join"):
        assert option in result.out
