"""`make demo`: a short simulated campaign → a balanced dataset → a Rerun recording → the
thesis's TCN trained on the dataset and evaluated against the PSD baseline as the thesis did.

Every step runs the real `slipkit` command (as a user would type it) on the simulated rig, so the
demo exercises ur-rtde over RTDE on loopback and pyusb against the emulated TakkTile board.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from maneuvers.plan import EXAMPLE_PLANS

OUT = Path("demo-out")
PLAN = EXAMPLE_PLANS / "demo_campaign.toml"
DEMO_EPOCHS = 15  # the TCN's training within the demo's minute: ~30 s on 2 cores


def _slipkit(console: Console, *args: str) -> None:
    console.print(f"[bold cyan]$ slipkit {' '.join(args)}[/bold cyan]")
    code = subprocess.call([sys.executable, "-m", "slipkit", *args])
    if code != 0:
        console.print(f"[red]error: `slipkit {args[0]}` exited with status {code}[/red]")
        raise SystemExit(code)


def _card_table(card: dict[str, object]) -> Table:
    """The dataset card's slip type × speed × curvature table (cf. thesis Table 4.1)."""
    table = Table(title="windows by slip type, speed and curvature (dataset card)")
    tables = card.get("table_4_1")
    rows = tables.get("all", []) if isinstance(tables, dict) else []
    columns = ["slip_type", "speed", "planar", "sphere", "cylinder-x", "cylinder-y", "total"]
    for key in columns:
        table.add_column(key.replace("_", " "), justify="left" if key in ("slip_type", "speed") else "right")
    for row in rows:
        table.add_row(*(str(row.get(key, "")) for key in columns))
    return table


def main() -> int:
    console = Console(highlight=False)
    start = time.monotonic()
    if OUT.exists():
        shutil.rmtree(OUT)
    trials, dataset = OUT / "trials", OUT / "dataset"
    console.rule("1/5  a one-minute campaign on the simulated rig")
    _slipkit(console, "run", str(PLAN), "--sim", "--out", str(trials))
    console.rule("2/5  one trial's streams, rates and health")
    first = sorted(trials.glob("*.mcap"))[0]
    _slipkit(console, "info", str(first))
    console.rule("3/5  a balanced, leak-free dataset")
    _slipkit(console, "export", str(trials), "-o", str(dataset), "--format", "parquet,npy,mat", "--seed", "0")
    console.rule("4/5  a Rerun recording of one slide")
    slide = next((p for p in sorted(trials.glob("*.mcap")) if "sphere-translation" in p.name), first)
    rrd = OUT / f"{slide.stem}.rrd"
    _slipkit(console, "view", str(slide), "--save", str(rrd))
    console.rule("5/5  slip detectors trained on the dataset and evaluated (thesis Tables 5.1-5.3)")
    tcn, psd, report = OUT / "tcn.npz", OUT / "psd.npz", OUT / "report"
    _slipkit(console, "train", str(dataset), "-o", str(tcn), "--epochs", str(DEMO_EPOCHS))
    _slipkit(console, "train", str(dataset), "--detector", "psd", "-o", str(psd))
    _slipkit(
        console, "evaluate", str(dataset), "--detector", "tcn", "--model", str(tcn),
        "--baseline", f"psd:{psd}", "--trials", str(trials), "-o", str(report),
    )  # fmt: skip
    card = json.loads((dataset / "card.json").read_text(encoding="utf-8"))
    console.rule("result")
    console.print(_card_table(card))
    console.print(f"trials:   {trials}/ ({len(list(trials.glob('*.mcap')))} MCAP files; `slipkit info FILE`)")
    console.print(f"dataset:  {dataset}/ (README.md is the dataset card; parquet, npy and mat inside)")
    console.print(f"viewer:   {rrd} (open with `.venv/bin/rerun {rrd}`)")
    console.print(f"detectors: {report}/report.md (tables, latency, inference time) and output.png")
    console.print(f"done in {time.monotonic() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
