"""Fixtures of the viewer tests: synthetic trials written with the TrialWriter, .rrd readers."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from sim.synthetic_maneuver import SURFACE_TOP_M, Script, write_trial


@pytest.fixture(scope="session")
def trial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Script]:
    """A planar trial with /maneuver/state (1000 samples)."""
    path = tmp_path_factory.mktemp("trials") / "slide.mcap"
    return path, write_trial(path)


@pytest.fixture(scope="session")
def bare_trial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Script]:
    """A cylinder trial without /maneuver/state whose configuration places the surface."""
    path = tmp_path_factory.mktemp("trials") / "bare.mcap"
    config = {"sim": {"world": {"surface_top_m": [0.5, -0.1, 0.25]}}}
    return path, write_trial(path, surface="cylinder", axis="y", maneuver=False, configuration=config)


def rows_by_entity(path: Path) -> dict[str, int]:
    """Temporal rows per entity of the first recording of an .rrd."""
    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


def static_entities(path: Path) -> set[str]:
    return {c.entity_path for c in RrdReader(path).stream() if c.is_static}


@pytest.fixture
def closed_port() -> int:
    """A loopback port nothing listens on (bound, read, released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    return port


__all__ = ["SURFACE_TOP_M", "rows_by_entity", "static_entities"]
