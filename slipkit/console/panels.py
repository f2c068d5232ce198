"""The console's panels as rich text, one line per row and never wrapped: at 80×24 a panel is
cut at its width (ellipsis) rather than pushing the rest of the screen down.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from rich.text import Text

from labeller.quicklook import TrialQuicklook
from maneuvers.review import CampaignProgress
from slipkit.console.live import LiveView

BAR_FULL_KPA = 10.0  # a zeroed pressure that fills a bar
MAX_BAR = 24
#: The fingertip's 2×3 layout seen from the back of the sensor: top row 5 4 3, bottom row 0 1 2.
LAYOUT = ((5, 4, 3), (0, 1, 2))
#: Stream names in the rates row (all four fit 40 columns).
SHORT_STREAM = {"takktile": "tk", "robot": "rb", "ft300": "ft", "sync": "sync"}
KEYS = (
    "←→↑↓ jog x/y  PgUp/PgDn z  m step/hold  z zero force  Esc STOP  t teach",
    "o run one  n next  k keep  b bad  r re-record  s surface  q quit",
)


def _fmt(value: float, spec: str, unit: str = "") -> str:
    return (format(value, spec) + unit) if math.isfinite(value) else "-"


def _lines(rows: Sequence[Text | str]) -> Text:
    text = Text("\n").join(Text(r) if isinstance(r, str) else r for r in rows)
    text.no_wrap = True
    text.overflow = "ellipsis"
    return text


def _bar(value_kpa: float, width: int) -> Text:
    if not math.isfinite(value_kpa):
        return Text("·" * width, style="dim")
    filled = round(min(abs(value_kpa) / BAR_FULL_KPA, 1.0) * width)
    return Text("█" * filled, style="cyan") + Text("·" * (width - filled), style="dim")


def shortened(name: str, width: int) -> str:
    """`name` in `width` columns, its start cut (a trial's conditions are at its end; the log
    has it whole)."""
    return name if len(name) <= width else "…" + name[len(name) - width + 1 :]


def _mode_line(view: LiveView, width: int) -> Text:
    recording = view.mode == "recording"
    mark = ("● ", "bold red") if recording else ("◌ ", "yellow" if view.mode != "idle" else "green")
    line = Text.assemble(mark, (view.mode, "bold"))
    if view.trial:
        line.append("  " + shortened(view.trial, width - len(line) - 2))
    return line


def _force_line(view: LiveView) -> Text:
    line = Text(f"force  {_fmt(view.force_n, '6.2f', ' N')}")
    if math.isfinite(view.target_n):
        line.append(f"  target {view.target_n:.2f} N")
    if view.contact:
        line.append("  CONTACT", style="bold yellow")
    return line


def live_panel(view: LiveView, *, width: int = 40, jog_mode: str = "") -> Text:
    """Pressures, force against target, TCP speed and ω, streams, phase and stroke, in `width`
    columns (the pressure bars take what the numbers leave, up to MAX_BAR)."""
    x, y, z = view.pose_mm
    bar_width = max(3, min(MAX_BAR, width // 3 - 10))  # "p5 " + bar + " +10.5 " per channel
    rows: list[Text | str] = [_mode_line(view, width)]
    phase = view.phase or "-"
    stroke = str(view.stroke) if view.stroke >= 0 else "-"
    rows.append(f"phase {phase}  stroke {stroke}  {_fmt(view.elapsed_s, '.1f', ' s')}")
    rows.append(_force_line(view))
    rows.append(f"TCP x {_fmt(x, '.1f')} y {_fmt(y, '.1f')} z {_fmt(z, '.1f')} mm")
    rows.append(f"    v {_fmt(view.speed_mmps, '.1f', ' mm/s')}  ω {_fmt(view.omega_radps, '.3f', ' rad/s')}")
    rates = "  ".join(f"{SHORT_STREAM.get(name, name)} {hz:.0f}" for name, hz in view.rates_hz.items()) or "-"
    rows.append(f"Hz {rates}")
    rows.append(f"dropped {view.dropped}  gaps {view.gaps}  skew {_fmt(view.skew_ms, '.2f', ' ms')}")
    for layout_row in LAYOUT:
        line = Text()
        for channel in layout_row:
            kpa = view.pressures_kpa[channel] if len(view.pressures_kpa) == 6 else math.nan
            line.append(f"p{channel} ")
            line.append_text(_bar(kpa, bar_width))
            line.append(f" {_fmt(kpa, '+5.1f'):>5} ")
        rows.append(line)
    if view.detector:
        rows.append(f"detector {view.detector}")
    if jog_mode:
        rows.append(Text(f"jog: {jog_mode}", style="dim"))
    if view.note:  # a dead-man lapse is how every hold ends: not an alarm
        rows.append(Text(view.note, style="dim" if view.note.startswith("dead-man") else "bold red"))
    return _lines(rows)


def campaign_panel(progress: CampaignProgress, *, plan: str, surface: str, next_trial: str) -> Text:
    """Trials done, left and bad, the time left, and what `next` would record (`next_trial`: a
    short description; the full name is in the log when it runs)."""
    rows: list[Text | str] = [
        Text.assemble(("plan ", "dim"), (plan, "bold"), ("  surface ", "dim"), (surface, "bold")),
        f"trials {progress.total}: done {progress.recorded}  bad {progress.bad}",
        f"left {progress.left}, ~{progress.time_left_s:.0f} s",
        Text("next trial", style="dim"),
        Text(next_trial or "- (all recorded)"),
    ]
    return _lines(rows)


def trial_panel(
    name: str, status: str, look: TrialQuicklook | None, verdict: str, note: str, *, width: int = 32
) -> Text:
    """The last trial: how it ended, its figures, and the operator's verdict."""
    head = Text.assemble(("last ", "dim"), shortened(name, width - 5))
    rows: list[Text | str] = [head]
    if look is not None:
        rows.append(f"{look.duration_s:.1f} s  slip {look.slip_fraction:.0%}")
        rows.append(f"force RMS error {_fmt(look.force_rms_error_n, '.2f', ' N')}")
        rows.append(f"gaps {look.gaps}  dropped {look.dropped}")
        rows.append(f"rate {look.effective_rate_hz:.2f} Hz")
    else:
        rows.append(status)
    if verdict:
        style = "bold red" if verdict == "bad" else "green"
        rows.append(Text.assemble(("marked ", "dim"), (verdict, style), f" {note}" if note else ""))
    else:
        rows.append(Text("k keep  b bad  r re-record", style="dim"))
    return _lines(rows)


def log_panel(messages: Sequence[str], height: int) -> Text:
    """The newest messages, oldest first."""
    return _lines(list(messages[-height:]))


def keys_panel() -> Text:
    return _lines([Text(k, style="dim") for k in KEYS])
