"""The console's keys and forms through Textual's pilot, on a rig that cannot be opened (what the
operator sees when the robot is unreachable), and the panels' pure parts. The terminal tests
(test_console_terminal.py) drive the whole session on the simulated rig."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
from textual.widgets import Input, Label

from maneuvers.campaign import RigEndpoints, RigProvider
from maneuvers.plan import EXAMPLE_PLANS, Plan, SurfaceSpec
from slipkit.console.app import ConfirmScreen, ConsoleApp, NoteScreen, RunOneScreen, maneuver_from_form
from slipkit.console.controller import ConsoleConfig, ConsoleController, ConsoleError, plan_loader
from slipkit.console.live import LiveView
from slipkit.console.panels import live_panel, shortened
from tests.cli import assert_error_line, slipkit

PLAN = EXAMPLE_PLANS / "demo_campaign.toml"
UNREACHABLE = "the robot at ur://127.0.0.250 did not answer"


def unreachable_rigs(plan: Plan) -> RigProvider:
    @contextlib.contextmanager
    def provide(surface: SurfaceSpec) -> Iterator[RigEndpoints]:
        raise ConsoleError(UNREACHABLE)
        yield  # a generator: the provider's shape

    return provide


def controller(tmp_path: Path, *, plan_path: Path | None = None, sim: bool = True) -> ConsoleController:
    load = plan_loader(plan_path or PLAN, sim=True, rig_file=None)
    config = ConsoleConfig(plan_path=plan_path, out_dir=tmp_path / "out", sim=sim)
    return ConsoleController(config, load=load, rigs=unreachable_rigs)


async def settle(pilot: object, app: ConsoleApp, text: str, timeout_s: float = 10.0) -> None:
    """Wait until the log shows `text`."""
    for _ in range(int(timeout_s / 0.05)):
        if any(text in m for m in app.messages):
            return
        await asyncio.sleep(0.05)
    raise AssertionError(f"{text!r} never logged; the log: {list(app.messages)}")


def test_form_values_are_checked_field_by_field() -> None:
    good = {"kind": "asterisk", "speed": "0.05", "directions": "primary", "force": "5", "repeats": "2"}
    maneuver = maneuver_from_form(good)
    assert (maneuver.kind, maneuver.speed_mps, maneuver.directions, maneuver.force_n, maneuver.repeats) == (
        "asterisk", 0.05, "primary", 5.0, 2)  # fmt: skip
    pendulum = maneuver_from_form({**good, "kind": "pendulum", "speed": "0.5"})
    assert (pendulum.angular_speed_radps, pendulum.speed_mps, pendulum.directions) == (0.5, None, None)
    static = maneuver_from_form({**good, "kind": "static", "speed": "3"})
    assert (static.hold_s, static.speed_mps) == (3.0, None)
    for field, value, message in (
        ("kind", "wiggle", "kind: 'wiggle' is not asterisk"),
        ("speed", "fast", "speed: 'fast' is not a number"),
        ("force", "-1", "force: must be a positive number"),
        ("force", "nan", "force: must be a positive number"),
        ("repeats", "1.5", "repeats: must be a whole number"),
    ):
        with pytest.raises(ValueError, match=message):
            maneuver_from_form({**good, field: value})


def test_long_names_are_shortened_at_their_start() -> None:
    name = "manual-20261225T115636-demo-planar-translation-5cmps-5N-r0"
    assert shortened(name, 80) == name
    cut = shortened(name, 30)
    assert len(cut) == 30 and cut.startswith("…") and cut.endswith("planar-translation-5cmps-5N-r0"[-29:])


def test_the_live_panel_shows_unknowns_as_dashes_and_keeps_its_width() -> None:
    text = live_panel(LiveView(mode="idle", pressures_kpa=(math.nan,) * 6), width=40)
    lines = text.plain.splitlines()
    assert lines[2].startswith("force  -") and "TCP x - y - z - mm" in lines[3]
    assert all(len(line) <= 40 for line in lines), lines
    assert all(f"p{c}" in text.plain for c in range(6))


def test_an_unreachable_rig_is_an_error_on_the_screen_and_the_keys_say_why(tmp_path: Path) -> None:
    async def run() -> None:
        app = ConsoleApp(controller(tmp_path), title="test")
        async with app.run_test(size=(80, 24)) as pilot:
            await settle(pilot, app, f"error: {UNREACHABLE}")
            await pilot.press("k")
            await settle(pilot, app, "error: no trial recorded yet in this session")
            await pilot.press("t")
            await settle(pilot, app, "error: no plan file to teach into")
            await pilot.press("down")  # a jog key with no rig: refused, never raised
            await settle(pilot, app, "jog refused: no rig is open")
            await pilot.press("n")
            await settle(pilot, app, "error: no rig is open")
            await pilot.press("q")
        assert app.return_code in (None, 0)

    asyncio.run(run())


def test_the_run_one_form_refuses_a_bad_value_and_esc_cancels(tmp_path: Path) -> None:
    async def run() -> None:
        app = ConsoleApp(controller(tmp_path), title="test")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.press("o")
            await pilot.pause(0.2)
            assert isinstance(app.screen, RunOneScreen)
            app.screen.query_one("#speed", Input).value = "fast"
            app.screen.query_one("#speed", Input).focus()
            await pilot.press("enter")
            await pilot.pause(0.2)
            assert isinstance(app.screen, RunOneScreen)  # still open, saying why
            assert "speed: 'fast' is not a number" in str(app.screen.query_one("#problem", Label).render())
            await pilot.press("escape")
            await pilot.pause(0.2)
            assert not isinstance(app.screen, RunOneScreen)
            await pilot.press("b")  # the note form opens; Esc marks nothing
            await pilot.pause(0.2)
            assert isinstance(app.screen, NoteScreen)
            await pilot.press("escape")
            await pilot.pause(0.2)
            assert not isinstance(app.screen, NoteScreen)
            assert not any("marked" in m for m in app.messages)

    asyncio.run(run())


def test_the_real_rig_opens_only_once_the_operator_says_the_surface_is_mounted(tmp_path: Path) -> None:
    async def run() -> None:
        plan = tmp_path / "plan.toml"
        plan.write_text(PLAN.read_text())
        app = ConsoleApp(controller(tmp_path, plan_path=plan, sim=False), title="test")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause(0.3)
            assert isinstance(app.screen, ConfirmScreen)
            assert "Mount the planar surface" in app.screen.question
            await pilot.press("n")
            await settle(pilot, app, "the planar surface is not open")
            assert not any(UNREACHABLE in m for m in app.messages)  # nothing was opened
            await pilot.press("s")
            await pilot.pause(0.3)
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("y")
            await settle(pilot, app, f"error: {UNREACHABLE}")  # opening was tried

    asyncio.run(run())


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--sim",), "error: the console needs a terminal"),
        ((), "error: the real rig needs a plan (PLAN.toml)"),
        (("no-such-plan.toml", "--sim"), "no-such-plan.toml"),
        (
            ("--sim", "--jog-speed", "80"),
            "error: --jog-speed/--jog-step: jog.speed_mps: 0.08 m/s exceeds the approach-speed ceiling",
        ),
        (
            ("--sim", "--jog-step", "50"),
            "error: --jog-speed/--jog-step: jog.step_m: 0.05 m exceeds the ceiling 0.01 m",
        ),
        (("--sim", "--detector", "nosuch"), "error:"),
    ],
)
def test_the_console_command_refuses_with_one_error_line(
    args: tuple[str, ...], message: str, tmp_path: Path
) -> None:
    result = slipkit("console", *args, cwd=tmp_path)
    assert_error_line(result, message)
    assert not (tmp_path / "console-out").exists()  # nothing made before the refusal
