"""`slipkit export --cluster`: the per-trial pass on Dask gives the single-process dataset, byte for byte,
even when a worker process is killed in the middle of the export."""

from __future__ import annotations

import os
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from distributed import Client, LocalCluster

from sim.synthetic_phases import TrialSpec, rotate, slide, static, write_trial
from tests.cli import assert_error_line, slipkit, slipkit_popen
from tests.labeller.conftest import dataset_files


@pytest.fixture(scope="module")
def long_trials(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Ten 2-minute trials: each task takes long enough to be caught in the middle."""
    folder = tmp_path_factory.mktemp("long")
    for i in range(10):
        phases = [
            static(2000),
            slide(3000, 0.05, 36.0 * i, stroke=0),
            static(2000),
            rotate(3000, 1.0, stroke=1),
        ]
        write_trial(
            folder,
            TrialSpec(trial_id=f"long_{i}", phases=phases, surface=("planar", "sphere")[i % 2], seed=i),
        )
    return folder


@pytest.fixture(scope="module")
def single_process(long_trials: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("single") / "ds"
    proc = slipkit("export", str(long_trials), "-o", str(out))
    assert proc.code == 0, proc
    return out


def _rerun_tasks(dask_scheduler: Any) -> list[str]:
    """Tasks the scheduler took back from a dead worker while it processed them (run on the scheduler)."""
    return sorted(
        {
            str(t.key)
            for t in dask_scheduler.transition_log
            if t.start == "processing" and t.stimulus_id.startswith("handle-worker-cleanup")
        }
    )


@pytest.fixture
def cluster() -> Iterator[tuple[LocalCluster, Client]]:
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as c,
        Client(c) as client,
    ):
        yield c, client


def test_a_local_cluster_gives_the_same_bytes(
    long_trials: Path, single_process: Path, tmp_path: Path
) -> None:
    proc = slipkit("export", str(long_trials), "-o", str(tmp_path / "ds"), "--cluster", "local:2")
    assert proc.code == 0, proc
    assert dataset_files(tmp_path / "ds") == dataset_files(single_process)


def test_a_killed_worker_changes_nothing(
    long_trials: Path, single_process: Path, tmp_path: Path, cluster: tuple[LocalCluster, Client]
) -> None:
    local, client = cluster
    pids: dict[str, int] = client.run(os.getpid)
    export = slipkit_popen(
        "export", str(long_trials), "-o", str(tmp_path / "ds"), "--cluster", local.scheduler_address
    )
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline and export.poll() is None:
        busy = [w for w, tasks in client.processing().items() if tasks]
        victim = busy[0] if busy else None
        time.sleep(0.005)
    assert victim is not None, "no task was seen running"
    os.kill(pids[victim], signal.SIGKILL)  # mid-task: it was processing a trial
    _, err = export.communicate(timeout=180)
    assert export.returncode == 0, err
    assert victim not in client.scheduler_info()["workers"]  # it did die (a new worker replaced it)
    assert client.run_on_scheduler(_rerun_tasks), "no task was run again"
    assert dataset_files(tmp_path / "ds") == dataset_files(single_process)


def test_cluster_errors_are_one_line(long_trials: Path, tmp_path: Path) -> None:
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = str(tmp_path / "ds")
    assert_error_line(
        slipkit("export", str(long_trials), "-o", out, "--cluster", f"tcp://127.0.0.1:{port}"),
        "no Dask scheduler",
    )
    assert_error_line(
        slipkit("export", str(long_trials), "-o", out, "--cluster", "everywhere"), "use local, local:N"
    )
    assert_error_line(slipkit("export", str(long_trials), "-o", out, "--cluster", "local:0"), "1..256")
    assert not (tmp_path / "ds").exists()
