"""Run every benchmark and print one table of their figures and ratios.

Each benchmark runs as `python -m bench.<name>` in its own process (so one's memory and threads do
not disturb the next) and reports through `bench._report`; the `BENCH-JSON` lines are collected
here. `--quick` passes each benchmark's shortening flags.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

BENCHES: dict[str, list[str]] = {  # name -> flags for --quick
    "trial_io": ["--minutes", "2"],
    "sim": ["--seconds", "3"],
    "takktile_stream": ["--seconds", "1"],
    "record": ["--seconds", "10"],
    "replay": ["--seconds", "10", "--repeats", "3"],
    "force": ["--quick"],
    "force_modes": ["--quick"],
    "export": ["--hours", "0.25"],
    "scale": ["--catalog-trials", "100", "--hours", "1"],
    "view": ["--minutes", "2"],
    "import": ["--seconds", "120"],
    "durability": ["--kills", "5", "--seconds", "10"],
    "arm_link": ["--repeats", "1"],
    "cli_startup": ["--repeats", "3"],
    "detect_inference": ["--calls", "500", "--repeats", "5", "--baseline-calls", "10"],
    "detect": ["--trials", "8"],
}
#: Benchmarks that need longer than `--timeout` (durability: 20 recordings of 30 s, one after
#: another; detect: the 48-trial campaign recorded on the simulated rig).
MIN_TIMEOUT_S: dict[str, float] = {"durability": 1800.0, "detect": 2700.0}


def run_one(name: str, flags: list[str], timeout_s: float) -> tuple[list[dict[str, Any]], str, float]:
    start = time.perf_counter()
    try:
        proc = subprocess.run(
            [sys.executable, "-m", f"bench.{name}", *flags],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            cwd=Path(__file__).resolve().parent.parent,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return [], f"timed out after {timeout_s:.0f} s", time.perf_counter() - start
    results = [
        json.loads(line.removeprefix("BENCH-JSON "))
        for line in proc.stdout.splitlines()
        if line.startswith("BENCH-JSON ")
    ]
    status = (
        "ok" if proc.returncode == 0 and results else (proc.stderr.strip().splitlines() or ["failed"])[-1]
    )
    return results, status, time.perf_counter() - start


def _fmt(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="shortened runs (a few minutes in all)")
    parser.add_argument("--only", nargs="*", default=None, help="benchmark names to run")
    parser.add_argument("--timeout", type=float, default=900.0, help="per benchmark, seconds")
    parser.add_argument("--all", action="store_true", help="every figure, not only those with a target")
    parser.add_argument("--save", type=Path, help="also write the collected results as JSON here")
    parser.add_argument("--markdown", type=Path, help="render a saved JSON file as a Markdown table and exit")
    args = parser.parse_args()
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text(encoding="utf-8"))))
        return 0
    console = Console(highlight=False)
    table = Table(
        title=f"slipkit benchmarks — {platform.node()} ({platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()})",
        show_lines=False,
    )
    for column in ("benchmark", "figure", "value", "target"):
        table.add_column(column)
    failures = 0
    collected: dict[str, Any] = {"machine": machine(), "quick": args.quick, "results": []}
    for name, quick_flags in BENCHES.items():
        if args.only and name not in args.only:
            continue
        if not (Path(__file__).parent / f"{name}.py").exists():
            table.add_row(name, "-", "not present", "")
            continue
        console.print(f"running bench.{name} …")
        timeout_s = max(args.timeout, MIN_TIMEOUT_S.get(name, 0.0))
        results, status, elapsed = run_one(name, quick_flags if args.quick else [], timeout_s)
        if status != "ok":
            failures += 1
            table.add_row(name, "status", status, "")
            continue
        collected["results"] += [dict(r, bench=name, wall_s=round(elapsed, 1)) for r in results]
        for result in results:
            targets = result.get("targets", {})
            for key, value in result["figures"].items():
                if args.all or key in targets:
                    table.add_row(result["name"], key, _fmt(value), targets.get(key, ""))
            if result.get("ratio"):
                label, value = result["ratio"]
                table.add_row(result["name"], f"ratio: {label}", f"{value:.3g}x", "")
        table.add_row(name, "wall time of the benchmark", f"{elapsed:.1f} s", "", end_section=True)
    console.print(table)
    if args.save:
        args.save.write_text(json.dumps(collected, indent=1), encoding="utf-8")
    return 1 if failures else 0


def machine() -> str:
    """The machine a run measured: host kind, cores, Python, and how busy it was."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"1-min load {load:.1f} at the end"
    )


def _cell(value: object) -> str:
    return str(value).replace("|", "\\|")


def markdown(collected: dict[str, Any]) -> str:
    """The headline figures (those with a target) and every ratio, one Markdown row each."""
    lines = [
        f"Machine: {collected['machine']}" + (" (quick run)" if collected.get("quick") else ""),
        "",
        "| benchmark | figure | value | target |",
        "|---|---|---|---|",
    ]
    for result in collected["results"]:
        targets = result.get("targets", {})
        for key, value in result["figures"].items():
            if key in targets:
                lines.append(
                    f"| {_cell(result['name'])} | {_cell(key)} | {_fmt(value)} | {_cell(targets[key])} |"
                )
        if result.get("ratio"):
            label, value = result["ratio"]
            lines.append(f"| {_cell(result['name'])} | ratio: {_cell(label)} | {value:.3g}x | |")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
