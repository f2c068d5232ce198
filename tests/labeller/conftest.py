"""Fixtures of the labeller tests: hand-made sample frames and synthetic trials on disk."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from schemas.metadata import RigInfo, TrialInfo
from schemas.trial import TrialWriter
from sim.synthetic_phases import TrialSpec, rotate, slide, static, write_trial


def dataset_files(root: Path) -> dict[str, bytes]:
    """Every file of a dataset (or any tree) by its relative path: equal trees, equal bytes."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def sample_frame(
    *,
    speed: Sequence[Sequence[float]],
    force_z: Sequence[float] | float = 5.0,
    pose_rotvec: Sequence[float] = (0.0, 0.0, 0.0),
    robot_valid: Sequence[bool] | None = None,
    period_ns: int = 10_000_000,
) -> pl.DataFrame:
    """A /sync/sample-like frame: one row per TCP twist (base frame), constant pose."""
    n = len(speed)
    data: dict[str, object] = {
        "stamp_ns": np.arange(n, dtype=np.int64) * period_ns + 1_000_000_000,
        "seq": np.arange(n, dtype=np.uint64),
        "takktile_seq": np.arange(n, dtype=np.uint64),
        "robot_valid": [True] * n if robot_valid is None else list(robot_valid),
    }
    twist = np.asarray(speed, dtype=np.float64).reshape(n, 6)
    forces = np.broadcast_to(np.asarray(force_z, dtype=np.float64), (n,))
    pose = np.array([0.4, 0.0, 0.3, *pose_rotvec])
    for i in range(6):
        data[f"tcp_pose_{i}"] = np.full(n, pose[i])
        data[f"tcp_speed_{i}"] = twist[:, i]
        data[f"tcp_force_{i}"] = forces if i == 2 else np.zeros(n)
        data[f"pressure_zeroed_counts_{i}"] = np.full(n, -100.0 - i)
    return pl.DataFrame(data)


def twist(vx: float = 0.0, vy: float = 0.0, vz: float = 0.0, wz: float = 0.0) -> list[float]:
    """A base-frame TCP twist."""
    return [vx, vy, vz, 0.0, 0.0, wz]


DOWN = (math.pi, 0.0, 0.0)


def standard_specs() -> list[TrialSpec]:
    """Six small trials over three curvatures, with strokes, gaps and an invalid stretch."""
    specs = []
    surfaces = [("planar", None), ("sphere", None), ("cylinder", "x")]
    for i in range(6):
        surface, axis = surfaces[i % 3]
        specs.append(
            TrialSpec(
                trial_id=f"trial_{i}",
                phases=[
                    static(250),
                    slide(300, 0.05, 45.0 * i, stroke=0),
                    static(200),
                    rotate(250, 1.0 if i % 2 else -1.0, stroke=1),
                    static(150),
                ],
                surface=surface,
                surface_axis=axis,
                with_maneuver=i % 2 == 0,
                gaps_after=[400] if i == 1 else [],
                seq_jumps_after=[700] if i == 2 else [],
                invalid_rows=list(range(900, 910)) if i == 3 else [],
                seed=i,
            )
        )
    return specs


@pytest.fixture(scope="session")
def trial_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six usable trials plus an unfinished, a corrupt and a stream-less one (read-only!)."""
    folder = tmp_path_factory.mktemp("trials")
    for spec in standard_specs():
        write_trial(folder, spec)
    (folder / "unfinished.mcap.partial").write_bytes((folder / "trial_0.mcap").read_bytes()[:5000])
    (folder / "corrupt.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)
    with TrialWriter(folder / "nosync.mcap", trial=TrialInfo(trial_id="nosync"), rig=RigInfo()):
        pass  # metadata only: no /sync/sample stream
    return folder


@pytest.fixture(scope="session")
def good_trials(trial_dir: Path) -> list[Path]:
    return sorted(trial_dir.glob("trial_*.mcap"))
