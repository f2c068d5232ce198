"""Benchmark: importing legacy ROS bags (`slipkit import`): samples per second, × real time.

    .venv/bin/python -m bench.import                 # a 5 min bag; 4 of them in parallel; 3 repeats
    .venv/bin/python -m bench.import --seconds 120   # shorter

Builds a ROS 1 bag like the prior rig's (takktile_ros Raw int32[] + Touch at 100 Hz, TwistStamped
and PoseStamped from the UR driver at 125 Hz: 4.5 messages per tactile frame) with rosbags'
writer, then times, medians over the repeats:

* one bag through `import_bags` (reading + the recorder's replay: handlers, SyncLoop, TrialSink),
  split into its reading and replay phases;
* several bags at once with `--jobs` worker processes (aggregate samples per second);
* the baseline, in the same run: a naive per-message loop (rosbags AnyReader, deserialise every
  message, latest-velocity lookup by bisect, message objects serialised and written one by one
  with the TrialWriter), timed on `--baseline-seconds` of the same data.

A "sample" is one /sync/sample (one tactile frame); real time = the bag's duration.
"""

# ruff: noqa: N999  (the module is named after the command it measures, as bench/run_all.py expects)
from __future__ import annotations

import argparse
import bisect
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench._report import report
from recorder.bagimport import BagFile, ImportOptions, import_bags, resolve_streams
from recorder.bagimport.columns import robot_columns, tactile_columns
from recorder.bagimport.convert import _PairedClock
from recorder.bagimport.series import read_series
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialWriter
from schemas.types import message_class
from sim.bagbuilder import BagSpec, recording, write_ros1_bag


def build_bags(root: Path, seconds: float, copies: int) -> tuple[Path, list[Path]]:
    rec = recording(seconds)
    one = write_ros1_bag(root / "legacy.bag", rec, BagSpec())
    many = []
    for i in range(copies):
        path = root / f"part{i}.bag"
        shutil.copyfile(one, path)
        many.append(path)
    return one, many


def timed_import(bags: list[Path], out: Path, jobs: int) -> tuple[float, int, float]:
    if out.exists():
        shutil.rmtree(out)
    out.mkdir()
    start = time.perf_counter()
    trials = import_bags(bags, ImportOptions(out_dir=out), jobs=jobs)
    elapsed = time.perf_counter() - start
    return elapsed, sum(t.samples for t in trials), sum(t.duration_s for t in trials)


def timed_read(bag: Path) -> float:
    start = time.perf_counter()
    with BagFile(bag) as opened:
        streams = resolve_streams({n: i.msgtype for n, i in opened.topics.items()})
        series = read_series([opened], streams)
    tactile_columns(series.get("raw"), series.get("pressure"))
    robot_columns(series["velocity"], series.get("pose"), series.get("wrench"))
    return time.perf_counter() - start


def naive_import(bag: Path, out: Path, seconds: float) -> tuple[float, int]:
    """The obvious loop: one deserialise, one message object, one serialise+write per message."""
    from rosbags.highlevel import AnyReader

    if out.exists():
        shutil.rmtree(out)
    out.mkdir()
    raw_cls, pressure_cls = (
        message_class("slipkit_msgs/msg/TakkTileRaw"),
        message_class("slipkit_msgs/msg/TakkTilePressure"),
    )
    robot_cls, sync_cls = (
        message_class("slipkit_msgs/msg/RobotState"),
        message_class("slipkit_msgs/msg/SyncSample"),
    )
    start = time.perf_counter()
    samples = 0
    times: list[int] = []
    speeds: list[list[float]] = []
    poses: list[list[float]] = []
    last_raw: Any = None
    nan6 = np.full(6, np.nan)
    clock = _PairedClock()  # log time = the bag's time, as in the importer
    trial = TrialInfo(trial_id="naive")
    with (
        AnyReader([bag]) as reader,
        TrialWriter(
            out / "naive.mcap", trial=trial, monotonic_ns=clock.monotonic_ns, wall_ns=clock.wall_ns
        ) as writer,
    ):
        t_end = reader.start_time + int(seconds * 1e9)
        for connection, t, data in reader.messages(stop=t_end):
            msg: Any = reader.deserialize(data, connection.msgtype)
            if connection.topic == "/tool_velocity":
                stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                v = msg.twist
                times.append(stamp)
                speeds.append([v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z])
                poses.append(poses[-1] if poses else [0.0] * 6)
                writer.write(
                    topics.ROBOT_STATE,
                    robot_cls(
                        header=writer.header(stamp),
                        seq=len(times) - 1,
                        controller_time_s=0.0,
                        receive_ns=t,
                        sample_ns=stamp,
                        tcp_pose=np.asarray(poses[-1]),
                        tcp_speed=np.asarray(speeds[-1]),
                        tcp_force=nan6,
                    ),
                    t,
                )
            elif connection.topic == "/tcp_pose":
                p = msg.pose.position
                if poses:
                    poses[-1] = [p.x, p.y, p.z, 0.0, 0.0, 0.0]
            elif connection.topic == "/takktile/raw":
                last_raw = msg
                writer.write(
                    topics.TAKKTILE_RAW,
                    raw_cls(
                        header=writer.header(t),
                        seq=samples,
                        receive_ns=t,
                        sample_ns=t,
                        pressure_adc=msg.pressure.astype(np.uint16),
                        temperature_adc=msg.temp.astype(np.uint16),
                    ),
                    t,
                )
                writer.write(
                    topics.TAKKTILE_PRESSURE,
                    pressure_cls(
                        header=writer.header(t),
                        seq=samples,
                        pressure_kpa=nan6,
                        pressure_zeroed_kpa=nan6,
                        temperature_c=(msg.temp - 498) / -5.35 + 25,
                    ),
                    t,
                )
            elif connection.topic == "/takktile/calibrated" and last_raw is not None:
                i = bisect.bisect_right(times, t) - 1
                speed = np.asarray(speeds[i]) if i >= 0 else nan6
                pose = np.asarray(poses[i]) if i >= 0 else nan6
                writer.write(
                    topics.SYNC_SAMPLE,
                    sync_cls(
                        header=writer.header(t),
                        seq=samples,
                        takktile_seq=samples,
                        robot_seq=max(i, 0),
                        stamp_ns=t,
                        sync_mode=1,
                        robot_valid=i >= 0,
                        robot_age_ns=t - times[i] if i >= 0 else 0,
                        robot_skew_ns=0,
                        pressure_kpa=nan6,
                        pressure_zeroed_kpa=nan6,
                        pressure_zeroed_counts=msg.pressure.astype(np.float64),
                        temperature_c=nan6,
                        tcp_pose=pose,
                        tcp_speed=speed,
                        tcp_force=nan6,
                    ),
                    t,
                )
                samples += 1
    return time.perf_counter() - start, samples


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=300.0, help="duration of the legacy bag (s)")
    parser.add_argument("--bags", type=int, default=4, help="bags in the parallel run")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline-seconds", type=float, default=60.0)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench-import-") as tmp:
        root = Path(tmp)
        one, many = build_bags(root, args.seconds, args.bags)
        single = [timed_import([one], root / "single", 1) for _ in range(args.repeats)]
        read_s = statistics.median(timed_read(one) for _ in range(args.repeats))
        parallel = [timed_import(many, root / "parallel", args.jobs) for _ in range(args.repeats)]
        base = [
            naive_import(one, root / "naive", min(args.baseline_seconds, args.seconds))
            for _ in range(args.repeats)
        ]

    def rate(runs: list[tuple[float, int, float]]) -> tuple[float, float, int]:
        elapsed = statistics.median(r[0] for r in runs)
        return runs[0][1] / elapsed, runs[0][2] / elapsed, runs[0][1]

    single_rate, single_rt, samples = rate(single)
    parallel_rate, parallel_rt, parallel_samples = rate(parallel)
    base_s = statistics.median(b[0] for b in base)
    base_rate = base[0][1] / base_s
    single_s = statistics.median(r[0] for r in single)
    figures: dict[str, float | int | str] = {
        "bag_seconds": args.seconds,
        "samples_per_bag": samples,
        "messages_per_sample": 4.5,
        "single_samples_per_s": round(single_rate),
        "single_x_real_time": round(single_rt, 1),
        "single_read_s": round(read_s, 3),
        "single_replay_s": round(single_s - read_s, 3),
        "single_read_us_per_sample": round(read_s / samples * 1e6, 1),
        "single_replay_us_per_sample": round((single_s - read_s) / samples * 1e6, 1),
        f"parallel_{args.bags}_bags_jobs_{args.jobs}_samples_per_s": round(parallel_rate),
        f"parallel_{args.bags}_bags_jobs_{args.jobs}_x_real_time": round(parallel_rt, 1),
        "parallel_samples": parallel_samples,
        "baseline_naive_samples_per_s": round(base_rate),
        "cpus": os.cpu_count() or 0,
    }
    report(
        "import",
        figures,
        ratio=("single-process import vs naive per-message loop", single_rate / base_rate),
        targets={
            "single_samples_per_s": "≥ 20000",
            "single_x_real_time": "≥ 200",
            f"parallel_{args.bags}_bags_jobs_{args.jobs}_samples_per_s": "≥ 20000",
        },
    )


if __name__ == "__main__":
    main()
