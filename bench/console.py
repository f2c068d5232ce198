"""Does the console's screen slow a recording? The same one-asterisk trial on the simulated rig,
recorded by the console's controller with its screen running (Textual, headless at 80×24, the
live panel refreshed as in a terminal) and without any screen, alternated; the timing report's
figures of each (effective rate, interval error p99, late ticks), medians and the ratio.

    python -m bench.console [--repeats 2]
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
import time
from pathlib import Path

from maneuvers.oneoff import ManualManeuver
from maneuvers.plan import EXAMPLE_PLANS
from schemas.trial import TrialReader
from slipkit.commands.console import _rigs
from slipkit.console.app import ConsoleApp
from slipkit.console.controller import ConsoleConfig, ConsoleController, plan_loader

PLAN = EXAMPLE_PLANS / "demo_campaign.toml"
MANEUVER = ManualManeuver(kind="asterisk", speed_mps=0.05, directions="primary", force_n=5.0)
FIGURES = ("rate_error_pct", "interval_p99_ms", "late_ticks", "overruns")


def _figures(path: Path) -> dict[str, float]:
    with TrialReader(path) as reader:
        t = reader.timing
    assert t is not None
    return {
        "rate_error_pct": (t.effective_rate_hz - 100.0),
        "interval_p99_ms": t.interval_error_p99_ns / 1e6,
        "late_ticks": float(t.late_ticks),
        "overruns": float(t.overruns),
    }


def _controller(out: Path) -> ConsoleController:
    load = plan_loader(PLAN, sim=True, rig_file=None)
    return ConsoleController(
        ConsoleConfig(plan_path=None, out_dir=out, sim=True), load=load, rigs=_rigs(True)
    )


def without_screen(out: Path) -> Path:
    controller = _controller(out)
    try:
        controller.open_surface("planar")
        (report,) = controller.run_one(MANEUVER)
    finally:
        controller.close()
    assert report.path is not None and report.status == "recorded", report
    return report.path


async def _with_screen(controller: ConsoleController) -> Path:
    app = ConsoleApp(controller, title="bench")
    async with app.run_test(size=(80, 24)) as pilot:
        while not controller.robot_url or controller.busy:
            await asyncio.sleep(0.1)
        reports = await asyncio.get_running_loop().run_in_executor(
            None, lambda: controller.submit(lambda: controller.run_one(MANEUVER)).result()
        )
        await pilot.pause(0.2)
    (report,) = reports
    assert report.path is not None and report.status == "recorded", report
    return report.path


def with_screen(out: Path) -> Path:
    controller = _controller(out)
    try:
        return asyncio.run(_with_screen(controller))
    finally:
        controller.close()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    runs: dict[str, list[dict[str, float]]] = {"without screen": [], "with screen": []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            for name, record in (("without screen", without_screen), ("with screen", with_screen)):
                started = time.monotonic()
                figures = _figures(record(Path(tmp) / f"{name}-{i}".replace(" ", "-")))
                runs[name].append(figures)
                shown = "  ".join(f"{k} {v:.4g}" for k, v in figures.items())
                print(f"{name:>15} run {i + 1}: {shown}  ({time.monotonic() - started:.0f} s)", flush=True)
    for key in FIGURES:
        base = statistics.median(r[key] for r in runs["without screen"])
        new = statistics.median(r[key] for r in runs["with screen"])
        ratio = f"{new / base:.2f}x" if base else "-"
        print(f"{key:>16}: without {base:.4g}  with {new:.4g}  ratio {ratio}")


if __name__ == "__main__":
    main()
