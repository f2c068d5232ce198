"""The console's screen and keys (Textual): the live panel, the campaign, the last trial, a log.

Jogging has a dead-man: a jog key asks the jogger to move for its dead-man timeout only, and
the terminal repeats a held key, so releasing the key (or losing the terminal, which ends the
key events) stops the arm within that timeout. Esc stops everything at once. The slow actions
(opening a surface's rig, a trial) run in one worker thread; the screen keeps refreshing.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any, ClassVar

from rich.text import Text
from textual import events
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Input, Label, Static

from labeller.quicklook import TrialQuicklook, quicklook
from maneuvers.jog import JogStatus
from maneuvers.oneoff import ManualManeuver
from slipkit.console import panels
from slipkit.console.controller import ConsoleController, ConsoleError
from slipkit.console.live import LiveView, from_jog, from_recording

_log = logging.getLogger(__name__)

REFRESH_S = 0.2
RECORDING_REFRESH_S = 0.5  # while a trial records: the screen yields to the recording (bench.console)
LOG_LINES = 3
#: Jog keys → base-frame directions (PgUp lifts the fingertip off the surface, PgDn lowers it).
JOG_KEYS: dict[str, tuple[float, float, float]] = {
    "right": (1.0, 0.0, 0.0),
    "left": (-1.0, 0.0, 0.0),
    "up": (0.0, 1.0, 0.0),
    "down": (0.0, -1.0, 0.0),
    "pageup": (0.0, 0.0, 1.0),
    "pagedown": (0.0, 0.0, -1.0),
}
RUN_ONE_FIELDS = (
    ("kind", "asterisk", "asterisk, pendulum or static"),
    ("speed", "0.05", "m/s (asterisk), rad/s (pendulum) or hold s (static)"),
    ("directions", "primary", "primary, oblique or all"),
    ("force", "5.0", "N"),
    ("repeats", "1", ""),
)


class NoteScreen(ModalScreen[str | None]):
    """Why the trial is bad (Enter keeps it, Esc cancels)."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "cancel")]

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("Mark the last trial bad. Note (Enter to mark, Esc to cancel):")
            yield Input(placeholder="e.g. the object shifted", id="note")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value.strip())

    def action_cancel(self) -> None:
        self.dismiss(None)


class ConfirmScreen(ModalScreen[bool]):
    """A yes/no question (y or Enter: yes; n or Esc: no)."""

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("y,enter", "answer(True)", "yes"),
        Binding("n,escape", "answer(False)", "no"),
    ]

    def __init__(self, question: str) -> None:
        super().__init__()
        self.question = question

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label(self.question)
            yield Label("y: yes   n: no", classes="hint")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


class RunOneScreen(ModalScreen[ManualManeuver | None]):
    """One maneuver's parameters (Tab between fields, Enter runs it, Esc cancels)."""

    BINDINGS: ClassVar[list[BindingType]] = [Binding("escape", "cancel", "cancel")]

    def compose(self) -> ComposeResult:
        with Vertical(id="dialog"):
            yield Label("Run one maneuver (Tab: next field, Enter: run, Esc: cancel)")
            for name, default, hint in RUN_ONE_FIELDS:
                with Horizontal(classes="field"):
                    yield Label(f"{name:>10} ", classes="name")
                    yield Input(value=default, id=name, placeholder=hint)
            yield Label("", id="problem")

    def on_input_submitted(self, event: Input.Submitted) -> None:
        values = {name: self.query_one(f"#{name}", Input).value.strip() for name, _, _ in RUN_ONE_FIELDS}
        try:
            maneuver = maneuver_from_form(values)
        except ValueError as exc:
            self.query_one("#problem", Label).update(f"[red]{exc}[/]")
            return
        self.dismiss(maneuver)

    def action_cancel(self) -> None:
        self.dismiss(None)


def maneuver_from_form(values: dict[str, str]) -> ManualManeuver:
    """The form's text → a maneuver (ValueError naming the field; the plan's checks follow)."""

    def number(name: str) -> float:
        try:
            value = float(values[name])
        except ValueError:
            raise ValueError(f"{name}: {values[name]!r} is not a number") from None
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"{name}: must be a positive number")
        return value

    kind = values["kind"].lower()
    if kind not in ("asterisk", "pendulum", "static"):
        raise ValueError(f"kind: {values['kind']!r} is not asterisk, pendulum or static")
    repeats = number("repeats")
    if repeats != int(repeats):
        raise ValueError("repeats: must be a whole number")
    speed = number("speed")
    return ManualManeuver(
        kind=kind,  # type: ignore[arg-type]  # checked above
        speed_mps=speed if kind == "asterisk" else None,
        directions=(values["directions"] or "primary") if kind == "asterisk" else None,
        angular_speed_radps=speed if kind == "pendulum" else None,
        hold_s=speed if kind == "static" else None,
        force_n=number("force"),
        repeats=int(repeats),
    )


class ConsoleApp(App[None]):
    """The operator's console (see the module docstring)."""

    TITLE = "slipkit console"
    CSS = """
    Screen { layout: vertical; }
    Static { text-wrap: nowrap; text-overflow: ellipsis; }
    #header { height: 1; background: $primary-background; }
    #main { height: auto; }
    #live { width: 1fr; min-width: 44; border: round $accent; padding: 0 1; }
    #side { width: 36; height: auto; }
    #live, #campaign, #trial { height: auto; }
    #campaign { height: auto; border: round $accent; padding: 0 1; }
    #trial { height: auto; border: round $accent; padding: 0 1; }
    #log { height: 1fr; min-height: 3; }
    #keys { height: 2; }
    #dialog { width: 70; height: auto; border: thick $accent; background: $surface; padding: 0 1; }
    .field { height: 3; }
    .name { width: 12; padding: 1 0; }
    NoteScreen, RunOneScreen, ConfirmScreen { align: center middle; }
    """
    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape", "stop", "STOP", priority=True),
        Binding("t", "teach", "teach"),
        Binding("o", "run_one", "run one"),
        Binding("n", "next", "next"),
        Binding("k", "keep", "keep"),
        Binding("b", "bad", "bad"),
        Binding("r", "rerecord", "re-record"),
        Binding("s", "surface", "surface"),
        Binding("m", "toggle_mode", "step/hold"),
        Binding("z", "zero", "zero force"),
        Binding("q", "quit_console", "quit"),
    ]

    def __init__(self, controller: ConsoleController, *, title: str = "") -> None:
        super().__init__()
        self.controller = controller
        self.header = title
        self.messages: deque[str] = deque(maxlen=50)
        self.step_mode = False
        self.look: TrialQuicklook | None = None
        self._jog_reason_ns = 0
        self._shown: dict[str, str] = {}  # each panel's text as last drawn
        self._app_thread = threading.get_ident()
        self._refreshed = 0.0

    # -- layout -----------------------------------------------------------------------------
    def compose(self) -> ComposeResult:
        yield Static(id="header")
        with Horizontal(id="main"):
            yield Static(id="live")
            with Vertical(id="side"):
                yield Static(id="campaign")
                yield Static(id="trial")
        yield Static(id="log")
        yield Static(panels.keys_panel(), id="keys")

    def on_mount(self) -> None:
        self._app_thread = threading.get_ident()
        self.controller.on_trial_start = lambda name: self._deliver(self.say, f"recording {name}")
        self.set_interval(REFRESH_S, self.refresh_panels)
        self.refresh_panels()
        self._open(self.controller.surface.name)

    def _open(self, name: str) -> None:
        """Open `name`'s rig; on the real rig once the operator says the surface is mounted."""

        def answered(mounted: bool | None) -> None:
            if mounted:
                self.say(f"opening the {name} surface")
                self._in_worker(lambda: self.controller.open_surface(name))
            else:
                self.say(f"the {name} surface is not open: s opens a surface")

        if self.controller.config.sim:
            answered(True)
        else:
            self.push_screen(ConfirmScreen(f"Mount the {name} surface under the fingertip. Ready?"), answered)

    def say(self, message: str) -> None:
        """A line in the log panel (and the log)."""
        _log.info("%s", message)
        self.messages.append(message)
        log = self.query_one("#log", Static)
        self._show(log, panels.log_panel(list(self.messages), max(LOG_LINES, log.content_size.height)))

    # -- refresh ----------------------------------------------------------------------------
    def live_view(self) -> LiveView:
        c = self.controller
        session, cycle, trial = c.session_status()
        if trial or session is not None:
            return from_recording(session, cycle, trial=trial, busy=c.busy)
        status = c.jog_status()
        if status is None:
            return LiveView(mode=c.busy or "no rig")
        return from_jog(status, c.busy)

    def refresh_panels(self) -> None:
        c = self.controller
        now = time.monotonic()
        if c.busy.startswith("recording") and now - self._refreshed < RECORDING_REFRESH_S:
            return  # every redraw takes the interpreter from the recording's threads
        self._refreshed = now
        live = self.query_one("#live", Static)
        width = live.content_size.width or 40
        mode = (
            f"step {c.config.jog.step_m * 1e3:g} mm"
            if self.step_mode
            else (f"hold {c.config.jog.speed_mps * 1e3:g} mm/s")
        )
        self._show(live, panels.live_panel(self.live_view(), width=width, jog_mode=mode))
        robot = c.robot_url
        self._show(
            self.query_one("#header", Static), Text(f"{self.header} · {robot}" if robot else self.header)
        )
        progress = c.progress()
        self._show(
            self.query_one("#campaign", Static),
            panels.campaign_panel(
                progress, plan=c.plan.name, surface=c.surface.name, next_trial=c.describe(progress.next_name)
            ),
        )
        self._note_jog(c.jog_status())
        last, trial = c.last, self.query_one("#trial", Static)
        side = trial.content_size.width or 32
        if last is None:
            self._show(trial, panels.trial_panel("-", "no trial yet", None, "", "", width=side))
        else:
            report = last.report
            self._show(
                trial,
                panels.trial_panel(
                    report.trial.name, report.message, self.look, last.verdict, last.note, width=side
                ),
            )
        log = self.query_one("#log", Static)
        self._show(log, panels.log_panel(list(self.messages), max(LOG_LINES, log.content_size.height)))

    def _show(self, widget: Static, content: Text) -> None:
        """Redraw `widget` only when its text changed, and lay the screen out again only when its
        height did: a redraw is the console's main cost, taken from the recording's threads
        (docs/console.md, bench.console)."""
        key = content.markup
        previous = self._shown.get(widget.id or "")
        if previous == key:
            return
        self._shown[widget.id or ""] = key
        relayout = previous is None or previous.count("\n") != key.count("\n")
        widget.update(content, layout=relayout)

    def _note_jog(self, status: JogStatus | None) -> None:
        """A new refusal or stop of the jogger, in the log in full (the panel cuts it)."""
        if status is None or status.reason_ns == self._jog_reason_ns:
            return
        self._jog_reason_ns = status.reason_ns
        if status.reason and not status.reason.startswith("dead-man"):
            self.say(f"jog: {status.reason}")

    # -- worker -----------------------------------------------------------------------------
    def _in_worker(self, job: Callable[[], Any], done: Callable[[Any], None] | None = None) -> None:
        """A slow action on the controller's worker thread; its result (or error) comes back here."""
        try:
            future = self.controller.submit(job)
        except ConsoleError as exc:
            self.say(str(exc))
            return

        def finished(result: Future[Any]) -> None:
            exc = result.exception()
            try:
                if exc is not None:  # shown on the screen; the console goes on
                    self._deliver(self.say, f"error: {exc}")
                elif done is not None:
                    self._deliver(done, result.result())
            except RuntimeError:  # the app has ended meanwhile
                _log.info("after the screen closed: %s", exc or "done")

        future.add_done_callback(finished)

    def _deliver(self, callback: Callable[[Any], None], value: Any) -> None:
        """`callback(value)` on the app's thread (a job that ended before its callback was added
        calls back on the app's own thread, where `call_from_thread` is refused)."""
        if threading.get_ident() == self._app_thread:
            callback(value)
        else:
            self.call_from_thread(callback, value)

    def _trials_done(self, reports: Any) -> None:
        for report in reports:
            ended = "" if report.status == "recorded" else f": {report.message}"
            self.say(f"{report.status} {report.trial.name}{ended}")
        last = self.controller.last
        self.look = None
        if last is not None and last.report.status == "recorded" and last.report.path is not None:
            path = last.report.path
            self._in_worker(lambda: quicklook(path), self._show_look)

    def _show_look(self, look: Any) -> None:
        self.look = look
        self.say(look.line())

    # -- keys -------------------------------------------------------------------------------
    def on_key(self, event: events.Key) -> None:
        direction = JOG_KEYS.get(event.key)
        if direction is None or self.screen is not self.screen_stack[0]:
            return
        event.stop()
        try:
            if self.step_mode:
                self.controller.jog_step(direction)
            else:
                self.controller.jog_hold(direction)
        except (ConsoleError, Exception) as exc:
            self.say(f"jog refused: {exc}")

    def action_stop(self) -> None:
        if self.screen is not self.screen_stack[0]:
            self.screen.dismiss(None)
            return
        self.controller.stop()
        self.say("STOP")

    def action_toggle_mode(self) -> None:
        self.step_mode = not self.step_mode

    def _act(self, action: Callable[[], str]) -> None:
        try:
            self.say(action())
        except (ConsoleError, Exception) as exc:
            self.say(f"error: {exc}")

    def action_teach(self) -> None:
        def teach() -> str:
            pose = self.controller.teach()
            shown = ", ".join(f"{v:.4f}" for v in pose)
            return f"taught {self.controller.surface.name}: start_pose = [{shown}]"

        self._act(teach)

    def action_next(self) -> None:
        self._in_worker(self.controller.run_next, self._trials_done)

    def action_run_one(self) -> None:
        def chosen(maneuver: ManualManeuver | None) -> None:
            if maneuver is not None:
                self._in_worker(lambda: self.controller.run_one(maneuver), self._trials_done)

        self.push_screen(RunOneScreen(), chosen)

    def action_keep(self) -> None:
        def keep() -> str:
            self.controller.mark(verdict="good")
            return "kept the last trial (marked good)"

        self._act(keep)

    def action_bad(self) -> None:
        def noted(note: str | None) -> None:
            if note is None:
                return

            def bad() -> str:
                self.controller.mark(verdict="bad", note=note)
                return f"marked the last trial bad: {note}"

            self._act(bad)

        self.push_screen(NoteScreen(), noted)

    def action_rerecord(self) -> None:
        self._in_worker(self.controller.rerecord, self._trials_done)

    def action_zero(self) -> None:
        self._in_worker(self.controller.zero_force, self.say)

    def action_surface(self) -> None:
        names = [s.name for s in self.controller.surfaces]
        current = self.controller.surface.name
        following = names[(names.index(current) + 1) % len(names)] if self.controller.robot_url else current
        self._open(following)

    def action_quit_console(self) -> None:
        if self.controller.busy.startswith("recording"):
            self.say("a trial is running: Esc stops it first")
            return
        self.exit()
