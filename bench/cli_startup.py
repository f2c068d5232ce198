"""Benchmark: start-up of the `slipkit` command line, per command.

    .venv/bin/python -m bench.cli_startup                  # 7 runs of each command
    .venv/bin/python -m bench.cli_startup --repeats 3
    .venv/bin/python -m bench.cli_startup --source DIR     # another checkout (e.g. main), same venv

Each command runs as a user runs it, `python -m slipkit ARGS` in a fresh process, on a small
synthetic trial or with an argument that ends it as soon as its libraries are loaded (`record`,
`sim` and `view` would otherwise start a rig, a server or write a recording). Figures: the median
wall time of each, its ratio to `python -c pass` measured in the same run (alternated with the
commands, so a busy moment hurts all alike), and its median CPU time (user + system, which a busy
machine inflates less than the wall time). Every command must exit as expected. The targets guard
the lazy imports (each was ~2 s when every command loaded Rerun, polars and scipy).

`--source DIR` runs the `slipkit` of another source tree with this interpreter (its packages
shadow the editable install: `python -m` puts the working directory first on sys.path).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench._report import report
from sim.synthetic import SyntheticTrial, write_synthetic_trial

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "maneuvers" / "example_plans" / "demo_campaign.toml"


def commands(tmp: Path, trial: Path) -> dict[str, tuple[list[str], int]]:
    """name -> (arguments, expected exit status); `{n}` is replaced by the run's number."""
    missing = tmp / "missing"
    return {
        "--help": (["--help"], 0),
        "info": (["info", str(trial)], 0),
        "recover": (["recover", str(trial), "-o", str(tmp / "recovered-{n}.mcap")], 0),
        "run --dry-run": (["run", str(PLAN), "--dry-run", "--out", str(missing)], 0),
        "record (refused)": (["record", str(missing), "--sim"], 2),
        "sim (refused)": (["sim", "--host", "8.8.8.8"], 1),
        "label": (["label", str(trial)], 0),
        "export": (["export", str(trial), "-o", str(tmp / "dataset-{n}")], 0),
        "view (refused)": (["view", str(missing / "t.mcap")], 1),
        "export-bag": (["export-bag", str(trial), "-o", str(tmp / "bags-{n}")], 0),
    }


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(argv: list[str], cwd: Path, expected: int) -> tuple[float, float]:
    """(wall s, CPU s) of one run of `argv`."""
    cpu = _children_cpu_s()
    started = time.perf_counter()
    proc = subprocess.run(
        argv, cwd=cwd, capture_output=True, text=True, stdin=subprocess.DEVNULL, check=False
    )
    elapsed = time.perf_counter() - started
    cpu = _children_cpu_s() - cpu
    if proc.returncode != expected:
        command = " ".join(argv[2:])
        raise SystemExit(f"error: {command} exited {proc.returncode}, not {expected}:\n{proc.stderr[-2000:]}")
    return elapsed, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--source", type=Path, default=ROOT, help="source tree whose slipkit runs")
    parser.add_argument("--only", nargs="*", default=None, help="command names (see the table)")
    args = parser.parse_args()
    source = args.source.resolve()
    with tempfile.TemporaryDirectory(prefix="slipkit-startup-") as tmp_name:
        tmp = Path(tmp_name)
        trial = write_synthetic_trial(tmp / "t.mcap", SyntheticTrial(duration_s=2.0))
        (tmp / "t-bags").mkdir()
        chosen = {k: v for k, v in commands(tmp, trial).items() if not args.only or k in args.only}
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in ["python -c pass", *chosen]}
        for n in range(max(1, args.repeats)):
            times["python -c pass"].append(timed([sys.executable, "-c", "pass"], source, 0))
            for name, (cmd, expected) in chosen.items():
                argv = [sys.executable, "-m", "slipkit", *(a.replace("{n}", str(n)) for a in cmd)]
                if name == "export-bag":
                    (tmp / f"bags-{n}").mkdir()
                times[name].append(timed(argv, source, expected))

    def median(name: str, which: int) -> float:
        return statistics.median(t[which] for t in times[name])

    baseline = median("python -c pass", 0)
    figures: dict[str, float | int | str] = {"source": str(source), "python -c pass s": round(baseline, 4)}
    for name in chosen:
        figures[f"{name} s"] = round(median(name, 0), 3)
        figures[f"{name} / python -c pass"] = round(median(name, 0) / baseline, 1)
        figures[f"{name} cpu s"] = round(median(name, 1), 3)
    help_s = median("--help", 0) if "--help" in chosen else float("nan")
    report(
        "cli_startup",
        figures,
        ratio=("slipkit --help / python -c pass", help_s / baseline),
        targets={
            "--help s": "< 1.5 s",  # all commands registered: export's options load labeller
            "info s": "< 1 s",
            "run --dry-run s": "< 1 s",
            "sim (refused) s": "< 1 s",
        },
    )


if __name__ == "__main__":
    main()
