"""The live status panel of a recording (rich): rates, drops, skew, force and the six pressures."""

from __future__ import annotations

import math

from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

from recorder.session import SessionStatus

BAR_WIDTH = 24
BAR_FULL_KPA = 10.0  # zeroed pressure that fills a bar


def _bar(value_kpa: float) -> Text:
    if not math.isfinite(value_kpa):
        return Text("·" * BAR_WIDTH, style="dim")
    filled = round(min(abs(value_kpa) / BAR_FULL_KPA, 1.0) * BAR_WIDTH)
    return Text("█" * filled, style="cyan") + Text("·" * (BAR_WIDTH - filled), style="dim")


def _fmt(value: float, spec: str) -> str:
    return format(value, spec) if math.isfinite(value) else "-"


def render_status(status: SessionStatus, *, trial: str, hint: str = "") -> RenderableType:
    """The panel for one status snapshot."""
    head = Text.assemble(
        ("● " if status.state == "recording" else "◌ ", "red" if status.state == "recording" else "yellow"),
        (f"{status.state}  ", "bold"),
        (f"{trial}  {status.elapsed_s:7.1f} s", ""),
        (f"   {hint}" if hint else "", "dim"),
    )
    streams = Table(show_edge=False, header_style="bold", pad_edge=False)
    for column, width in (
        ("stream", 8),
        ("Hz", 6),
        ("received", 8),
        ("dropped", 7),
        ("gaps", 4),
        ("reconnects", 10),
        ("state", 24),
    ):  # fixed widths: no jumping columns
        streams.add_column(
            column, justify="left" if column in ("stream", "state") else "right", min_width=width
        )
    for name, s in status.streams.items():
        streams.add_row(
            name,
            f"{status.rates_hz.get(name, 0.0):.1f}",
            str(s.received),
            str(s.dropped + s.missed),
            str(s.gaps + s.losses),
            str(s.reconnects),
            Text("ok", "green") if s.connected else Text("lost, reconnecting", "bold red"),
        )
    streams.add_row(
        "sync",
        f"{status.rates_hz.get('sync', 0.0):.1f}",
        str(status.synced),
        "-",
        "-",
        "-",
        f"pending {status.pending}, late ticks {status.late_ticks}",
    )
    parts: list[RenderableType] = [head, streams]
    last = status.last
    if last is not None:  # the newest tick's samples: show the newest
        robot = last.robot
        force, speed = robot.tcp_force[-1].tolist(), robot.tcp_speed[-1].tolist()
        parts.append(
            Text(
                f"skew {int(robot.skew_ns[-1]) / 1e6:.2f} ms   age {int(robot.age_ns[-1]) / 1e6:.2f} ms   "
                f"normal force {_fmt(force[2], '.2f')} N   "
                f"speed {_fmt(math.hypot(speed[0], speed[1]) * 1000, '.1f')} mm/s"
                + ("" if robot.valid[-1] else "   robot data invalid"),
            )
        )
        bars = Table.grid(padding=(0, 1))
        for channel, (kpa, zeroed) in enumerate(
            zip(last.pressure_kpa[-1].tolist(), last.pressure_zeroed_kpa[-1].tolist(), strict=True)
        ):
            bars.add_row(f"p{channel}", _bar(zeroed), f"{_fmt(kpa, '8.3f')} kPa", f"{_fmt(zeroed, '+.3f')}")
        parts.append(bars)
    detector = _detector_line(status)
    if detector is not None:
        parts.append(detector)
    return Group(*parts)


def _detector_line(status: SessionStatus) -> Text | None:
    """The live detector's newest answer and its counts, or why it stopped."""
    if status.detector is None:
        return None
    if status.detector_failure is not None:
        return Text(f"detector stopped: {status.detector_failure}", style="bold red")
    c = status.detector
    counts = f"answered {c.get('answered', 0)}, dropped {c.get('dropped', 0)}"
    last = status.detector_last
    if last is None or len(last) == 0:
        return Text(f"detector: no answer yet   {counts}", style="dim")
    slip = bool(last.slip[-1])
    return Text.assemble(
        "detector: ",
        ("SLIP  " if slip else "static", "bold red" if slip else "green"),
        f"  p {float(last.probability[-1]):.2f}   {counts}",
    )
