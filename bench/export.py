"""Benchmark: export one hour of 100 Hz trials (labelled, windowed, balanced, split; parquet + npy).

Writes synthetic trials with the TrialWriter (12 x 5 min = 1 h by default) into a temp dir, then
times `labeller.export_dataset` (the default formats and npy layout) over half of them and over
all of them, each in a fresh process that reports its wall time and peak RSS (ru_maxrss), so
memory growth with hours shows; and once more over all of them with the materialised npy layout
(`--npy-layout windows`), for the size of the npy dataset in both layouts. The baseline reads
every message of a subset with the mcap reader and the mcap_ros2 decoder and labels it in Python,
scaled up to the same number of samples.

    python -m bench.export [--hours 1] [--trial-minutes 5] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench._report import report
from labeller.config import ExportConfig, LabelConfig, NpyLayout
from labeller.pipeline import export_dataset
from sim.synthetic_phases import Phase, TrialSpec, rotate, slide, static, write_trial

SURFACES = (("planar", None), ("sphere", None), ("cylinder", "x"), ("cylinder", "y"))
SPEEDS_MPS = (0.05, 0.075, 0.1)


def campaign_spec(k: int, minutes: float) -> TrialSpec:
    """Trial k of a campaign: asterisk strokes or pendulum rotations, cycling surfaces and speeds."""
    surface, axis = SURFACES[k % len(SURFACES)]
    speed = SPEEDS_MPS[k % len(SPEEDS_MPS)]
    pendulum = k % 3 == 2
    samples = int(minutes * 60 * 100)
    phases: list[Phase] = []
    stroke = 0
    while sum(p.samples for p in phases) < samples:
        phases.append(static(100))
        if pendulum:
            phases.append(rotate(150, 1.0 if stroke % 2 == 0 else -1.0, stroke=stroke))
        else:
            phases.append(slide(200, speed, 45.0 * (stroke % 8), stroke=stroke))
        stroke += 1
    extra = sum(p.samples for p in phases) - samples
    last = phases[-1]
    phases[-1] = Phase(
        last.samples - extra, last.vx_mps, last.vy_mps, last.omega_radps, last.force_n, last.stroke
    )
    return TrialSpec(
        trial_id=f"bench_{k:03d}",
        phases=phases,
        maneuver="pendulum" if pendulum else "asterisk",
        surface=surface,
        surface_axis=axis,
        speed_mps=None if pendulum else speed,
        direction_deg=None,
        with_maneuver=True,
        seed=k,
    )


def cpu_seconds() -> float:
    """User + system CPU time of this process, all threads (the export's own thread pools too)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def npy_bytes(root: Path) -> tuple[int, int]:
    """Bytes of the npy dataset: every file under npy/, and the pressure arrays with their index."""
    files = [p for p in (root / "npy").rglob("*") if p.is_file()]
    pressure = ("pressure_", "samples_", "window_start")
    return sum(p.stat().st_size for p in files), sum(
        p.stat().st_size for p in files if p.name.startswith(pressure)
    )


def child(out: Path, layout: str, files: list[Path]) -> None:
    """Run one export in this process and print its time, peak RSS and npy bytes as JSON."""
    config = ExportConfig() if layout == "default" else ExportConfig(npy_layout=NpyLayout(layout))
    cpu = cpu_seconds()
    start = time.perf_counter()
    result = export_dataset(files, out, config)
    seconds = time.perf_counter() - start
    cpu = cpu_seconds() - cpu
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    windows = sum(sum(s["windows"].values()) for s in result.card["splits"].values())
    label_s = result.seconds["label"]
    npy, pressure = npy_bytes(out)
    figures = {"seconds": seconds, "cpu_s": cpu, "label_s": label_s, "peak_mb": peak_mb, "windows": windows}
    print(json.dumps(figures | {"npy_bytes": npy, "pressure_bytes": pressure}))


def run_child(out: Path, files: list[Path], layout: str = "default") -> dict[str, float]:
    proc = subprocess.run(
        [sys.executable, "-m", "bench.export", "--child", str(out), layout, *map(str, files)],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parent.parent,
    )
    result: dict[str, float] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def baseline_label(path: Path, config: LabelConfig) -> int:
    """Per message: mcap reader + mcap_ros2 decoder, then the label rule in plain Python."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    labelled = 0
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=["/sync/sample"]):
            rx, ry, rz = msg.tcp_pose[3:6]
            theta = math.sqrt(rx * rx + ry * ry + rz * rz) or 1e-12
            kx, ky, kz = rx / theta, ry / theta, rz / theta
            c, s = math.cos(theta), math.sin(theta)
            v = (msg.tcp_speed[0], msg.tcp_speed[1], msg.tcp_speed[2])
            w = (msg.tcp_speed[3], msg.tcp_speed[4], msg.tcp_speed[5])
            f_ = (msg.tcp_force[0], msg.tcp_force[1], msg.tcp_force[2])
            # columns of R = the sensor axes in the base frame (Rodrigues)
            col = []
            for e in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
                dot = kx * e[0] + ky * e[1] + kz * e[2]
                cross = (ky * e[2] - kz * e[1], kz * e[0] - kx * e[2], kx * e[1] - ky * e[0])
                col.append(tuple(e[i] * c + cross[i] * s + (kx, ky, kz)[i] * dot * (1 - c) for i in range(3)))
            vx = sum(col[0][i] * v[i] for i in range(3))
            vy = sum(col[1][i] * v[i] for i in range(3))
            wz = sum(col[2][i] * w[i] for i in range(3))
            fz = abs(sum(col[2][i] * f_[i] for i in range(3)))
            speed = math.hypot(vx, vy)
            ok = msg.robot_valid and speed < config.invalid_speed_mps and fz >= config.contact_force_n
            labelled += ok and (speed > config.slip_speed_mps or abs(wz) > config.slip_omega_radps)
    return labelled


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--trial-minutes", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(Path(args.child[0]), args.child[1], [Path(p) for p in args.child[2:]])
        return
    n_trials = max(2, round(args.hours * 60 / args.trial_minutes))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "trials").mkdir()
        start = time.perf_counter()
        files = [write_trial(root / "trials", campaign_spec(k, args.trial_minutes)) for k in range(n_trials)]
        generate_s = time.perf_counter() - start
        samples = n_trials * int(args.trial_minutes * 6000)
        runs: dict[str, list[dict[str, float]]] = {"half": [], "full": [], "windows": []}
        plan = [("half", files[: n_trials // 2], "default"), ("full", files, "default")]
        plan.append(("windows", files, str(NpyLayout.WINDOWS)))
        for r in range(args.repeats):
            for name, subset, layout in plan:
                out = root / f"out_{name}_{r}"
                runs[name].append(run_child(out, subset, layout))
                shutil.rmtree(out)  # steady state: the page cache recycles the last export's pages
        subset = files[:2]
        start, cpu = time.perf_counter(), time.process_time()
        for path in subset:
            baseline_label(path, LabelConfig())
        baseline_s = (time.perf_counter() - start) * n_trials / len(subset)
        baseline_cpu = (time.process_time() - cpu) * n_trials / len(subset)
    full_s = statistics.median(r["seconds"] for r in runs["full"])
    full_cpu = statistics.median(r["cpu_s"] for r in runs["full"])
    half_s = statistics.median(r["seconds"] for r in runs["half"])
    label_s = statistics.median(r["label_s"] for r in runs["full"])
    windows_s = statistics.median(r["seconds"] for r in runs["windows"])
    new_bytes, new_pressure = runs["full"][0]["npy_bytes"], runs["full"][0]["pressure_bytes"]
    old_bytes, old_pressure = runs["windows"][0]["npy_bytes"], runs["windows"][0]["pressure_bytes"]
    full_mb = statistics.median(r["peak_mb"] for r in runs["full"])
    half_mb = statistics.median(r["peak_mb"] for r in runs["half"])
    hours = samples / 100 / 3600
    report(
        "export",
        {
            "trials": n_trials,
            "hours of data": round(hours, 3),
            "samples": samples,
            "windows kept": int(runs["full"][0]["windows"]),
            "generate trials s": generate_s,
            f"export {hours / 2:g} h s (median)": half_s,
            f"export {hours:g} h s (median)": full_s,
            f"peak RSS {hours / 2:g} h MB (median)": half_mb,
            f"peak RSS {hours:g} h MB (median)": full_mb,
            "peak RSS growth full/half": full_mb / half_mb,
            "  of which pass 1 (read, label, window, stage) s": label_s,
            f"export {hours:g} h, materialised npy layout s (median)": windows_s,
            "baseline (per-message mcap_ros2 + Python label) s, scaled": baseline_s,
            "ratio baseline / pass 1 (same work)": baseline_s / label_s,
            "ratio baseline / full export": baseline_s / full_s,
            # CPU seconds do not grow when other work shares the cores, unlike wall time
            f"export {hours:g} h CPU s (median, all threads)": full_cpu,
            "baseline CPU s, scaled": baseline_cpu,
            "ratio baseline / full export, CPU": baseline_cpu / full_cpu,
            "npy dataset MB (samples layout)": new_bytes / 1e6,
            "npy dataset MB (materialised layout)": old_bytes / 1e6,
            "ratio npy materialised / samples (all files)": old_bytes / new_bytes,
            "  pressure + window index MB (samples layout)": new_pressure / 1e6,
            "  pressure tensors MB (materialised layout)": old_pressure / 1e6,
            "  ratio pressure materialised / samples + index": old_pressure / new_pressure,
        },
        ratio=("baseline / full export", baseline_s / full_s),
        targets={
            f"export {hours:g} h s (median)": f"<= {hours:g} s (1 s per hour)",
            "peak RSS growth full/half": "~1",
            "ratio baseline / pass 1 (same work)": ">= 10",
            "ratio baseline / full export": ">= 20",
            "ratio npy materialised / samples (all files)": ">= 50",
        },
    )


if __name__ == "__main__":
    main()
