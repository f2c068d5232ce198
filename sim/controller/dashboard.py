"""The dashboard server on port 29999: a line protocol, one reply line per command.

Answers what ur-rtde 1.6.5 asks (`PolyscopeVersion`, `get serial number`, `is in remote control`,
`stop` → exactly ``Stopped``) plus the common status queries. Every new connection gets the
welcome line; reconnecting clients open new connections, all of them are served. A line longer
than `MAX_LINE_BYTES` (no command is near it) closes the connection.
"""

from __future__ import annotations

import socket
from collections.abc import Callable
from dataclasses import dataclass

from sim.controller.reactor import LineConnection, Reactor
from sim.controller.rtde_fields import ControllerVersion
from sim.controller.state import ControllerState, RuntimeState

WELCOME = "Connected: Universal Robots Dashboard Server"
SERIAL_NUMBER = "20185500042"
MAX_LINE_BYTES = 4096


@dataclass
class DashboardContext:
    """What the dashboard may read and do."""

    state: ControllerState
    version: ControllerVersion
    stop_program: Callable[[], None]
    clear_protective_stop: Callable[[], None]
    remote_control: bool = True


def _polyscope_version(version: ControllerVersion) -> str:
    return f"URSoftware {version} (Jan 01 2024)"


def answer(ctx: DashboardContext, line: str) -> str:
    """The dashboard's reply to one command line."""
    command = line.strip()
    lower = command.lower()
    state = ctx.state
    simple = {
        "polyscopeversion": _polyscope_version(ctx.version),
        "get serial number": SERIAL_NUMBER,
        "get robot model": "UR10",
        "is in remote control": "true" if ctx.remote_control else "false",
        "robotmode": f"Robotmode: {state.robot_mode.name}",
        "safetymode": f"Safetymode: {state.safety_mode.name}",
        "safetystatus": f"Safetystatus: {state.safety_mode.name}",
        "running": f"Program running: {str(state.runtime_state == RuntimeState.PLAYING).lower()}",
        "programstate": f"{state.runtime_state.name} rtde_control",
        "get loaded program": "Loaded program: <unnamed>",
        "isprogramsaved": "true <unnamed>",
        "power on": "Powering on",
        "power off": "Powering off",
        "brake release": "Brake releasing",
        "close popup": "closing popup",
        "close safety popup": "closing safety popup",
        "play": "Starting program",
        "pause": "Pausing program",
        "get operational mode": "NONE",
        "is remote control enabled": "true" if ctx.remote_control else "false",
    }
    if lower in simple:
        return simple[lower]
    if lower == "stop":
        ctx.stop_program()
        return "Stopped"
    if lower == "unlock protective stop":
        ctx.clear_protective_stop()
        return "Protective stop releasing"
    if lower.startswith("popup"):
        return "showing popup"
    if lower.startswith("load"):
        return f"Loading program: {command[4:].strip()}"
    if lower == "quit":
        return "Disconnected"
    return f"could not understand: '{command}'"


class DashboardConnection(LineConnection):
    """One dashboard client."""

    max_line_bytes = MAX_LINE_BYTES

    def __init__(self, sock: socket.socket, reactor: Reactor, ctx: DashboardContext) -> None:
        super().__init__(sock, reactor)
        self.ctx = ctx
        self.send((WELCOME + "\n").encode())

    def on_line(self, raw: bytes) -> None:
        line = raw.decode("utf-8", "replace")
        if not line.strip():
            return
        self.send((answer(self.ctx, line) + "\n").encode())
        if line.strip().lower() == "quit":
            self.close()
