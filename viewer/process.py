"""The native Rerun viewer as a process: find the binary rerun-sdk ships, start it, wait for it.

`rr.spawn` looks the binary up on PATH only (so `.venv/bin/slipkit` run without an activated venv
fails) and blocks up to ~10 s before giving up with a warning; here the binary is taken from the
rerun_cli package, the viewer binds loopback only, and a viewer that dies at start (no display) is
reported with its exit code.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from importlib import util
from pathlib import Path

from viewer.errors import ViewerConnectionError

LOOPBACK = "127.0.0.1"


def grpc_url(port: int, host: str = LOOPBACK) -> str:
    """The SDK's URL of a viewer's (or proxy's) gRPC endpoint."""
    return f"rerun+http://{host}:{port}/proxy"


def viewer_executable() -> Path:
    """The `rerun` viewer binary: the one inside the rerun_cli package, else `rerun` on PATH.

    The package's binary comes first: `.venv/bin/rerun` is a Python wrapper that runs it as a
    child, so stopping the wrapper would leave the viewer running.
    """
    candidates: list[Path] = []
    spec = util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        candidates.append(Path(spec.origin).with_name("rerun"))
    found = shutil.which("rerun")
    if found:
        candidates.append(Path(found))
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ViewerConnectionError(
        "cannot find the Rerun viewer binary (`rerun`); it ships with rerun-sdk: is the slipkit "
        "environment installed? Use --save and open the .rrd with another viewer instead."
    )


def _viewer_env() -> dict[str, str]:
    """Our environment, marked like rr.spawn marks its viewer (an app run by an SDK)."""
    return {**os.environ, "RERUN_APP_ONLY": "true"}


def port_open(host: str, port: int, timeout_s: float = 0.2) -> bool:
    """Whether something accepts TCP connections on host:port."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def spawn_viewer(*, port: int = 9876, memory_limit: str = "75%", timeout_s: float = 15.0) -> str:
    """Start a native viewer listening on loopback `port` (or reuse one there); returns its gRPC URL.

    The viewer is detached (its own session) so it stays open after slipkit exits, like `rr.spawn`.
    """
    url = grpc_url(port)
    if port_open(LOOPBACK, port):
        return url
    command = [
        str(viewer_executable()), "--port", str(port), "--bind", LOOPBACK,
        "--memory-limit", memory_limit, "--expect-data-soon",
    ]  # fmt: skip
    process = subprocess.Popen(  # our own argument list, no shell
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
        env=_viewer_env(),
    )
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if port_open(LOOPBACK, port):
            return url
        code = process.poll()
        if code is not None:
            raise ViewerConnectionError(
                f"the Rerun viewer exited at start (exit code {code}); is there a display? "
                "Use --save to write an .rrd, or --serve-web to view in a browser."
            )
        time.sleep(0.05)
    process.terminate()
    raise ViewerConnectionError(
        f"the Rerun viewer did not listen on {LOOPBACK}:{port} within {timeout_s:.0f} s; "
        "is the port taken by another program?"
    )


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """Linux: the served viewer gets SIGTERM when slipkit dies, so it cannot outlive it."""
    pr_set_pdeathsig = 1
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def _wait_listening(process: subprocess.Popen[bytes], port: int, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if port_open(LOOPBACK, port):
            return
        code = process.poll()
        if code is not None:
            raise ViewerConnectionError(f"{what} exited at start (exit code {code}).")
        time.sleep(0.05)
    stop_process(process)
    raise ViewerConnectionError(f"{what} did not listen on {LOOPBACK}:{port} within {timeout_s:.0f} s.")


def serve_files(
    files: Sequence[Path], *, web_port: int, grpc_port: int, timeout_s: float = 15.0
) -> subprocess.Popen[bytes]:
    """Start `rerun --serve-web` on loopback for .rrd files; returns once the web page is served.

    The SDK's `serve_web_viewer` binds its HTTP server to all interfaces; the viewer binary's
    `--bind` covers both the web and the gRPC server. The caller stops it with `stop_process`.
    """
    command = [
        str(viewer_executable()), "--serve-web", "--bind", LOOPBACK, "--web-viewer-port", str(web_port),
        "--port", str(grpc_port), *(str(f) for f in files),
    ]  # fmt: skip
    process = subprocess.Popen(  # our own argument list, no shell
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=_die_with_parent if sys.platform == "linux" else None,  # noqa: PLW1509
        env=_viewer_env(),
    )
    _wait_listening(process, web_port, timeout_s, "the Rerun web viewer server")
    return process


def stop_process(process: subprocess.Popen[bytes], timeout_s: float = 5.0) -> None:
    """Terminate a child we started, then kill it if it does not exit in time."""
    if process.poll() is not None:
        return
    process.terminate()
    try:
        process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout_s)
