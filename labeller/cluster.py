"""The export's per-trial pass (read, label, window, stage) as Dask tasks (`--cluster`).

`local[:N]` starts N worker processes on this machine (one thread each: a trial's labelling holds
the GIL, so processes, not threads, use the cores); `tcp://HOST:PORT` uses a running scheduler,
e.g. one dask-jobqueue started on SLURM (docs/scale.md). The global steps (balancing, splits,
writing, the card) stay in this process, on the gathered index, so the dataset is byte-identical
to a single-process export. A worker that dies mid-task is replaced and its task run again by Dask
(a task is pure: it rewrites its own staged file); one that keeps dying fails the export.

With a remote scheduler the workers must see the trial files and the dataset's staging folder
under the same paths (a cluster's shared filesystem). Only this module imports Dask (the
`cluster` extra).
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from concurrent.futures import CancelledError, Executor
from contextlib import contextmanager
from dataclasses import dataclass

from labeller.errors import ClusterError

log = logging.getLogger(__name__)

_LOCAL = re.compile(r"^local(?::(\d+))?$")
CONNECT_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class ClusterConfig:
    """Where the per-trial tasks run: a scheduler's address, or `workers` local processes."""

    address: str | None = None
    workers: int = 2

    @classmethod
    def parse(cls, text: str) -> ClusterConfig:
        """`local`, `local:4` or `tcp://10.0.0.5:8786`."""
        match = _LOCAL.match(text.strip())
        if match:
            workers = int(match.group(1) or 2)
            if not 1 <= workers <= 256:
                raise ClusterError(f"--cluster {text}: the number of local workers must be 1..256")
            return cls(workers=workers)
        if re.match(r"^(tcp|tls|inproc|ucx)://\S+$", text.strip()):
            return cls(address=text.strip())
        raise ClusterError(f"--cluster {text!r}: use local, local:N or a scheduler address tcp://HOST:PORT")

    def describe(self) -> str:
        return self.address or f"a local Dask cluster of {self.workers} worker processes"


@contextmanager
def cluster_executor(config: ClusterConfig) -> Iterator[Executor]:
    """A concurrent.futures Executor whose tasks run on the cluster; ClusterError for Dask's failures."""
    try:
        from distributed import Client, LocalCluster
        from distributed.comm.core import CommClosedError
        from distributed.scheduler import KilledWorker
    except ImportError as exc:
        raise ClusterError("--cluster needs Dask: pip install 'slipkit[cluster]'") from exc
    quiet = not logging.getLogger().isEnabledFor(logging.INFO)
    if quiet:
        # Dask logs to stderr itself (INFO on start and close, with tracebacks of benign races
        # at shutdown); without -v the export's own progress and error line are what a user sees
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
    cluster = None
    try:
        if config.address is None:
            cluster = LocalCluster(
                n_workers=config.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
                # CRITICAL: a worker's heartbeat racing the scheduler's close logs an ERROR with a
                # traceback; a task's real failure comes back through its future.
                silence_logs=logging.CRITICAL if quiet else logging.INFO,
            )
        client = Client(cluster if cluster is not None else config.address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as exc:
        if cluster is not None:
            cluster.close()
        raise ClusterError(f"{config.describe()}: no Dask scheduler answers ({exc})") from exc
    log.info("export tasks on %s (%d workers)", config.describe(), len(client.scheduler_info()["workers"]))
    try:
        yield client.get_executor(pure=False)
    except KilledWorker as exc:
        raise ClusterError(
            f"a trial's task killed its Dask worker again and again, giving up: {exc}"
        ) from exc
    except (CancelledError, CommClosedError) as exc:
        raise ClusterError(f"lost the Dask scheduler at {config.describe()} ({exc or 'cancelled'})") from exc
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
