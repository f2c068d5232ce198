"""Benchmark: the shipped detectors on the thesis campaign, measured as the thesis did.

Records `thesis_campaign.toml` on the simulated rig (48 trials, ~15 min; `--trials N` records an
evenly spread subset, `--cache DIR` keeps the trials for the next run), exports a dataset, and for
the TCN (trained with `slipkit train`) and the PSD detector reports: Table 5.1's weighted
accuracy, precision, recall and F1 on the test split, mean detection latency per condition (slip
type x speed x curvature) on the test trials, inference p99 per window (target <= 2 ms), training
time, and the replay pace (`--rate 1`: p99 tick interval error <= 1 ms; `--rate max`: >= 100x).
The ratio is the TCN's weighted F1 over the PSD's (the thesis: the TCN beats the baseline).
A detector whose training fails is printed "not available".

    python -m bench.detect [--trials 48] [--cache DIR] [--plan PLAN.toml]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from bench._report import report
from detectors.errors import DetectorError
from detectors.evaluate import Evaluation, EvaluationConfig, evaluate_dataset
from labeller.config import ExportConfig
from labeller.pipeline import export_dataset
from slipkit.commands.evaluate import replay_outputs

if TYPE_CHECKING:
    from detectors.base import Detector
    from detectors.trialrun import OutputSource
    from maneuvers.plan import Plan

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "maneuvers" / "example_plans" / "thesis_campaign.toml"
NOT_AVAILABLE = "not available"
ATTEMPTS = 3  # tries of a trial before the benchmark leaves it out
Figures = dict[str, float | int | str]


def subset(plan: Plan, count: int) -> Plan:
    """`count` of the plan's trials, evenly spread over it (so every surface and maneuver shows)."""
    total = len(plan.trials)
    if count >= total:
        return plan
    # The middle of each of `count` equal stretches: the plan lists 9 translation then 3 rotation
    # trials per surface, so the starts of stretches would pick translations only.
    picks = sorted({math.floor((k + 0.5) * total / count) for k in range(count)})
    return dataclasses.replace(plan, trials=tuple(plan.trials[k] for k in picks))


def record(plan_path: Path, count: int, out_dir: Path) -> tuple[list[Path], list[str], int]:
    """The trials recorded on the simulated rig as `slipkit run --sim` does (kept ones reused),
    the names of those that did not complete in `ATTEMPTS` tries (left out), and how many were
    recorded in this run."""
    from maneuvers.campaign import CampaignConfig, CampaignRunner, finished_path
    from maneuvers.errors import ManeuverError
    from maneuvers.plan import load_plan
    from maneuvers.planrig import recorder_rig
    from recorder.errors import RecorderError
    from slipkit.commands.run import SIM_START_POSE, _for_sim, _sim_rigs  # the rigs `run --sim` uses

    plan = subset(_for_sim(load_plan(plan_path, default_start_pose=SIM_START_POSE)), count)
    config = CampaignConfig(out_dir=out_dir, resume=True, source="simulated", recorder_rig=recorder_rig(plan))
    tries: dict[str, int] = {}
    dropped: list[str] = []
    fresh = 0
    while True:
        # A loaded 2-core machine can starve the emulated FT300 and stop a trial (the safety rule
        # the real rig has); a resumed campaign records it again, as an operator would.
        try:
            reports = CampaignRunner(plan, config, _sim_rigs(plan)).run()
        except (ManeuverError, RecorderError) as exc:
            tries["(campaign)"] = tries.get("(campaign)", 0) + 1
            print(f"  campaign failed: {exc}")
            if tries["(campaign)"] >= ATTEMPTS:
                raise SystemExit(f"bench.detect: the campaign failed {ATTEMPTS} times") from exc
            continue
        fresh += sum(r.status == "recorded" for r in reports)
        failed = [r for r in reports if r.status not in ("recorded", "skipped")]
        if not failed:
            return [finished_path(out_dir, t) for t in plan.trials], dropped, fresh
        name = failed[0].trial.name
        tries[name] = tries.get(name, 0) + 1
        print(f"  try {tries[name]}: trial {name} did not record: {failed[0].message}")
        if tries[name] >= ATTEMPTS:
            dropped.append(name)
            plan = dataclasses.replace(plan, trials=tuple(t for t in plan.trials if t.name != name))


def _load(spec: str, model: Path | None) -> Detector:
    """A shipped detector from its model file."""
    from detectors.registry import load_detector

    return load_detector(spec, model)


def train(kind: str, dataset: Path, out: Path) -> tuple[Path | None, float | str]:
    """`slipkit train` of one detector kind: the model file and the training wall time."""
    args = [sys.executable, "-m", "slipkit", "train", str(dataset), "-o", str(out)]
    if kind != "tcn":
        args[4:4] = ["--detector", kind]
    started = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - started
    if proc.returncode != 0:
        reason = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        print(f"  {kind}: training {NOT_AVAILABLE} ({reason})")
        return None, NOT_AVAILABLE
    return out, seconds


def detector_figures(
    kind: str, dataset: Path, trials_dir: Path, work: Path, outputs: OutputSource | None
) -> tuple[Figures, Evaluation | None]:
    """Table 5.1, latency per condition, inference and training time of one shipped detector."""
    model, seconds = train(kind, dataset, work / f"{kind}.npz")
    figures: Figures = {f"{kind} training s": seconds}
    try:
        detector = _load(kind, model) if model is not None else None
    except DetectorError as exc:
        print(f"  {kind}: {NOT_AVAILABLE} ({exc})")
        detector = None
    if detector is None:
        figures[f"{kind} F1"] = NOT_AVAILABLE
        return figures, None
    result = evaluate_dataset(
        dataset, detector, trials_dir=trials_dir, config=EvaluationConfig(), rate=1.0, outputs=outputs
    )
    s = result.scores
    figures |= {
        f"{kind} accuracy": s.accuracy,
        f"{kind} precision": s.weighted_precision,
        f"{kind} recall": s.weighted_recall,
        f"{kind} F1": s.weighted_f1,
        f"{kind} F1 slip class": s.f1,
        f"{kind} inference p50 ms": result.inference.p50_ms,
        f"{kind} inference p99 ms": result.inference.p99_ms,
    }
    lat = result.latency
    if lat.overall is not None:
        figures[f"{kind} latency mean ms"] = lat.overall.mean_ms
        figures[f"{kind} latency missed"] = f"{lat.overall.missed} of {lat.overall.transitions}"
        for row in lat.rows:
            figures[f"{kind} latency {'/'.join(row.key)} ms"] = row.mean_ms
    return figures, result


def replay_figures(paths: list[Path]) -> Figures:
    """The replay's pace and tick interval error, at real pace (one trial) and as fast as possible."""
    from recorder.replay import replay_trials

    real = replay_trials(paths[:1], rate=1.0, consumers=[])
    fast = replay_trials(paths, rate=None, consumers=[])
    return {
        "replay --rate 1 pace": real.pace,
        "replay --rate 1 p99 interval error ms": real.tick_error_p99_ms or 0.0,
        "replay --rate max pace": fast.pace,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--plan", type=Path, default=PLAN, help="campaign plan (default: the thesis's)")
    parser.add_argument("--trials", type=int, default=48, help="record an evenly spread subset of N trials")
    parser.add_argument(
        "--cache", type=Path, default=None, help="keep the recorded trials here and reuse them"
    )
    parser.add_argument(
        "--latency",
        choices=("replay", "offline"),
        default="replay",
        help="replay each test trial at real pace with the detector live (the thesis's way), or offline",
    )
    args = parser.parse_args()
    outputs = replay_outputs(1.0) if args.latency == "replay" else None
    with tempfile.TemporaryDirectory(prefix="bench-detect-") as tmp:
        work = Path(tmp)
        trials_dir = args.cache or work / "trials"
        started = time.perf_counter()
        paths, dropped, fresh = record(args.plan, args.trials, trials_dir)
        record_s = time.perf_counter() - started
        dataset = work / "dataset"
        started = time.perf_counter()
        card = export_dataset(paths, dataset, ExportConfig()).card
        figures: Figures = {
            "trials": len(paths),
            "trials left out (did not complete)": len(dropped),
            "trials recorded in this run": fresh,
            "record s (this run)": record_s,
            "export s": time.perf_counter() - started,
            "test trials": card["splits"]["test"]["trials"],
            "test windows": sum(card["splits"]["test"]["windows"].values()),
            "latency measured": (
                "replay at real pace, the detector live beside the recorder's loop"
                if outputs is not None
                else "offline (detector slid over each test trial, batch-1 calls timed)"
            ),
        }
        results: dict[str, Evaluation | None] = {}
        for kind in ("tcn", "psd"):
            found, results[kind] = detector_figures(kind, dataset, trials_dir, work, outputs)
            figures |= found
        figures |= replay_figures(paths)
    tcn, psd = results["tcn"], results["psd"]
    ratio = None
    if tcn is not None and psd is not None and psd.scores.weighted_f1 > 0:
        ratio = ("TCN F1 / PSD F1", tcn.scores.weighted_f1 / psd.scores.weighted_f1)
    else:
        figures["ratio TCN F1 / PSD F1"] = NOT_AVAILABLE
    report(
        "detect",
        figures,
        ratio=ratio,
        targets={
            "tcn inference p99 ms": "<= 2",
            "psd inference p99 ms": "<= 2",
            "replay --rate 1 p99 interval error ms": "<= 1",
            "replay --rate max pace": ">= 100",
        },
    )


if __name__ == "__main__":
    main()
