"""`make demo`: the longest end-to-end path on the simulated rig, with its results shown."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from rich.console import Console

from schemas.summary import summarize
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from slipkit.commands.info import render

OUT = Path("demo-out")


def main() -> int:
    console = Console(highlight=False)
    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir()
    console.rule("slipkit demo: a synthetic trial through the trial-file layer")
    path = write_synthetic_trial(OUT / "synthetic.mcap", SyntheticTrial(duration_s=10.0, raw_streams=True))
    render(summarize(path), console)
    console.print(f"\nwrote {path}; inspect it with `.venv/bin/slipkit info {path}`")
    return 0


if __name__ == "__main__":
    sys.exit(main())
