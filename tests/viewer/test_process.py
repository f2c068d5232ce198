"""The viewer binary: found, reused when already listening, served on loopback only."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

from sim.synthetic_maneuver import Script
from viewer import ViewerConnectionError, WebServer, serve_web, spawn_viewer, viewer_executable
from viewer.process import LOOPBACK, port_open


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def test_viewer_binary_is_the_real_one() -> None:
    exe = viewer_executable()
    assert exe.is_file()
    assert exe.parent.name == "rerun_cli"  # not the .venv/bin Python wrapper


def test_spawn_reuses_a_listening_viewer() -> None:
    with socket.socket() as server:
        server.bind((LOOPBACK, 0))
        server.listen()
        port = int(server.getsockname()[1])
        assert spawn_viewer(port=port) == f"rerun+http://127.0.0.1:{port}/proxy"


def test_web_viewer_is_served_on_loopback_and_stops(trial: tuple[Path, Script]) -> None:
    server = WebServer(web_port=_free_port(), grpc_port=_free_port())
    seen: dict[str, bool] = {}

    def started(url: str) -> None:
        seen["url"] = url.startswith(f"http://127.0.0.1:{server.web_port}/")
        seen["web"] = port_open(LOOPBACK, server.web_port)
        seen["grpc"] = port_open(LOOPBACK, server.grpc_port)

    viewed = serve_web([trial[0]], server, serve_s=0.5, started=started)
    assert seen == {"url": True, "web": True, "grpc": True}
    assert [v.trial_id for v in viewed] == ["slide"]
    assert not port_open(LOOPBACK, server.web_port)  # the server stopped with the call


def test_busy_port_is_refused(trial: tuple[Path, Script]) -> None:
    with socket.socket() as busy:
        busy.bind((LOOPBACK, 0))
        busy.listen()
        port = int(busy.getsockname()[1])
        with pytest.raises(ViewerConnectionError, match=f"port {port} on 127.0.0.1 is in use"):
            serve_web([trial[0]], WebServer(web_port=port, grpc_port=_free_port()), serve_s=1.0)
