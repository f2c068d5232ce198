"""Shared fixtures: simulated rigs (emulated UR10 + world feed) in their own processes.

* ``sim_rig_pool`` (session): ``pool.get(controller="cb3", surface="planar", seed=0)`` starts a
  rig on a free 127.0.0.x the first time and returns the same one afterwards; all are stopped
  at the end of the session, and a rig no test of a module asked for is stopped when that module
  ends (an idle rig costs 6 % of a core, 15 % for an e-Series one; restarting one, ~0.4 s). Use
  it for tests that leave no lasting state behind.
* ``sim_rig`` / ``sim_rig_eseries``: the pooled CB3 / e-Series rig on the plane, reset (arm
  home, at rest, protective stop cleared) before each test. Disconnect any
  ``RTDEControlInterface`` you open (``stopScript()`` then ``disconnect()``), or the next test's
  interface finds its input registers IN_USE.
* ``make_sim_rig``: a factory for a private rig, ``make_sim_rig(controller="e-series",
  surface="sphere", lifetime_s=5)``, stopped when the test ends (for fault tests).
* ``moving_trial`` (session): a ~2 s trial recorded live from the pooled CB3 rig, the arm sliding
  and turning (`tests.replaytrials`): a trial to replay. Read it, never change it.

Every rig is killed with its process group on teardown and exits by itself when pytest dies.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from sim.launcher import SimRig, SimRigConfig


class SimRigPool:
    """Rigs shared by a whole test session, one per configuration."""

    def __init__(self) -> None:
        self._rigs: dict[tuple[Any, ...], SimRig] = {}
        self._asked: set[tuple[Any, ...]] = set()  # since the last `stop_idle()`

    def get(self, **overrides: Any) -> SimRig:
        config = SimRigConfig(**overrides)
        key = (config.controller, config.version, config.surface, config.seed, config.host)
        self._asked.add(key)
        rig = self._rigs.get(key)
        if rig is None or not rig.alive:
            rig = SimRig(config).start()
            self._rigs[key] = rig
        return rig

    def stop_idle(self) -> None:
        """Stop the rigs nobody asked for since the last call."""
        for key in [k for k in self._rigs if k not in self._asked]:
            self._rigs.pop(key).stop()
        self._asked.clear()

    def close(self) -> None:
        for rig in self._rigs.values():
            rig.stop()
        self._rigs.clear()


@pytest.fixture(scope="session")
def sim_rig_pool() -> Iterator[SimRigPool]:
    pool = SimRigPool()
    try:
        yield pool
    finally:
        pool.close()


@pytest.fixture(scope="module", autouse=True)
def _stop_idle_sim_rigs(sim_rig_pool: SimRigPool) -> Iterator[None]:
    """At the end of each module, stop the pooled rigs that none of its tests asked for."""
    yield
    sim_rig_pool.stop_idle()


@pytest.fixture
def sim_rig(sim_rig_pool: SimRigPool) -> SimRig:
    """The shared CB3 rig on the plane, reset before the test."""
    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    rig.faults.reset()
    return rig


@pytest.fixture
def sim_rig_eseries(sim_rig_pool: SimRigPool) -> SimRig:
    """The shared e-Series (500 Hz) rig on the plane, reset before the test."""
    rig = sim_rig_pool.get(controller="e-series", surface="planar")
    rig.faults.reset()
    return rig


@pytest.fixture
def make_sim_rig() -> Iterator[Callable[..., SimRig]]:
    """A factory of private rigs (keyword arguments of SimRigConfig), stopped after the test."""
    rigs: list[SimRig] = []

    def make(**overrides: Any) -> SimRig:
        rig = SimRig(SimRigConfig(**overrides))
        rigs.append(rig)
        return rig.start()

    try:
        yield make
    finally:
        for rig in rigs:
            rig.stop()


@pytest.fixture(scope="session")
def moving_trial(sim_rig_pool: SimRigPool, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A ~2 s trial recorded live from the pooled CB3 rig, to replay (read only)."""
    from tests.replaytrials import record_moving_trial

    rig = sim_rig_pool.get(controller="cb3", surface="planar")
    return record_moving_trial(rig, tmp_path_factory.mktemp("moving-trial"), "moving")
