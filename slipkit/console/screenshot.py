"""The console's screenshots for the docs: the real app on the simulated rig, mid-trial, at 80×24
and 160×48 (SVG, as Textual exports its screen).

    python -m slipkit.console.screenshot docs/

writes docs/console-80x24.svg and docs/console-160x48.svg (about half a minute: it starts the
simulated rig and records one asterisk into a temporary folder).
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from maneuvers.plan import EXAMPLE_PLANS
from slipkit.commands.console import _rigs
from slipkit.console.app import ConsoleApp
from slipkit.console.controller import ConsoleConfig, ConsoleController, plan_loader

SIZES = ((80, 24), (160, 48))
PLAN = EXAMPLE_PLANS / "demo_campaign.toml"
RECORDING_S = 2.0  # into the trial: the strokes have begun, every stream has a rate
TIMEOUT_S = 120.0


def shot_name(size: tuple[int, int]) -> str:
    return f"console-{size[0]}x{size[1]}.svg"


async def _until(ready: Callable[[], object], what: str) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not ready():
        if time.monotonic() > deadline:
            raise TimeoutError(f"no {what} within {TIMEOUT_S:g} s")
        await asyncio.sleep(0.1)


async def _shoot(controller: ConsoleController, folder: Path) -> list[Path]:
    app = ConsoleApp(controller, title="slipkit console · plan demo · simulated")
    written: list[Path] = []
    async with app.run_test(size=SIZES[0]) as pilot:
        await _until(lambda: controller.robot_url and not controller.busy, "open rig")
        await pilot.press("o")
        await pilot.pause(0.5)
        await pilot.press("enter")
        await _until(lambda: app.live_view().mode == "recording", "recording")
        await asyncio.sleep(RECORDING_S)
        for size in SIZES:
            await pilot.resize_terminal(*size)
            await pilot.pause(0.6)  # a refresh at the new size
            path = folder / shot_name(size)
            path.write_text(app.export_screenshot(title=f"slipkit console {size[0]}×{size[1]}"))
            written.append(path)
        controller.stop()
        await _until(lambda: not controller.busy, "the trial set aside")
    return written


def take(folder: Path) -> list[Path]:
    """Write the screenshots into `folder`; their paths."""
    with tempfile.TemporaryDirectory() as tmp:
        load = plan_loader(PLAN, sim=True, rig_file=None)
        config = ConsoleConfig(plan_path=None, out_dir=Path(tmp), sim=True)
        controller = ConsoleController(config, load=load, rigs=_rigs(True))
        try:
            return asyncio.run(_shoot(controller, folder))
        finally:
            controller.close()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("folder", type=Path, help="where the SVGs go (docs/)")
    for path in take(parser.parse_args().folder):
        print(path)


if __name__ == "__main__":
    main()
