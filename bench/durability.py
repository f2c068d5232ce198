"""Benchmark: SIGKILL `slipkit record --sim` at random points; how much does `slipkit recover` lose?

    .venv/bin/python -m bench.durability                  # 20 kills of 30 s recordings (~7 min)
    .venv/bin/python -m bench.durability --kills 5 --parallel 2

Each kill point is a fresh `slipkit record --sim --duration SECONDS` run, killed with SIGKILL at a
uniformly random time (seeded) after its `.partial` appeared; `slipkit recover` then rebuilds it.
A recording that ends by itself before its kill point (a crash that is not ours to measure here) is
counted and replaced by a fresh one, at most twice.

Loss of one kill, per stream = (host monotonic time right after `kill()` returned) − (the host
monotonic stamp of the stream's last message in the recovered file): `stamp_ns` of `/sync/sample`
and `receive_ns` of `/takktile/raw` and `/robot/state`, the raw messages. The kill time is the
truth, measured here; nothing is taken from the trial's own metadata. The promise
(docs/trial-format.md) is loss ≤ 0.5 s every time; the ratio is the worst loss over it.

The cost of flushing that often: the same recovered messages rewritten offline (virtual clock)
through `TrialWriter` with the old 0.5 s interval and with today's default, medians over repeats,
as write CPU per recorded second and file size.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from bench._report import percentile, report
from schemas import topics
from schemas.metadata import TrialInfo
from schemas.trial import TrialReader, TrialWriter, WriterConfig

ROOT = Path(__file__).resolve().parent.parent
PROMISE_S = 0.5
OLD_INTERVAL_S = 0.5
RETRIES = 2
#: The stream → its column holding the host monotonic time of the sample.
STAMPS = {
    topics.SYNC_SAMPLE: "stamp_ns",
    topics.TAKKTILE_RAW: "receive_ns",
    topics.ROBOT_STATE: "receive_ns",
}
SHORT = {topics.SYNC_SAMPLE: "sync", topics.TAKKTILE_RAW: "raw", topics.ROBOT_STATE: "robot"}


@dataclass(frozen=True)
class Kill:
    """One recording killed at `offset_s` after its `.partial` appeared."""

    index: int
    offset_s: float
    loss_s: dict[str, float]  # per stream; all data since the open when nothing was recovered
    recover_code: int
    messages: int
    path: Path | None  # the recovered trial

    @property
    def worst_s(self) -> float:
        return max(self.loss_s.values())


class DiedEarlyError(RuntimeError):
    """The recording ended by itself before its kill point (not a durability figure)."""


def start_recording(out: Path, name: str, seconds: float) -> tuple[subprocess.Popen[bytes], Path, Path]:
    """`slipkit record OUT --sim --trial NAME --duration SECONDS` in the background, its output going
    to OUT/NAME.log: (the process, the `.partial` it will write, the log)."""
    log = out / f"{name}.log"
    command = [sys.executable, "-m", "slipkit", "record", str(out), "--sim", "--trial", name]
    with log.open("w") as log_file:
        proc = subprocess.Popen(
            [*command, "--duration", f"{seconds:g}"],
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=log_file,
            stderr=subprocess.STDOUT,
        )
    return proc, out / f"{name}.mcap.partial", log


def kill_with_retries(index: int, offset_s: float, seconds: float, out: Path) -> tuple[Kill, list[str]]:
    """`kill_one`, again in a fresh recording (up to twice) if one ended before its kill point."""
    early: list[str] = []
    for attempt in range(RETRIES + 1):
        try:
            return kill_one(index, offset_s, seconds, out, attempt), early
        except DiedEarlyError as exc:
            print(f"retrying: {exc}", file=sys.stderr)
            early.append(str(exc))
    raise RuntimeError(f"kill point {index}: every recording ended by itself: {early}")


def kill_one(index: int, offset_s: float, seconds: float, out: Path, attempt: int = 0) -> Kill:
    """Record, SIGKILL at `offset_s` into the recording, recover, measure."""
    name = f"kill-{index:02d}-{attempt}"
    proc, partial, log = start_recording(out, name, seconds)
    try:
        deadline = time.monotonic() + 120
        while not partial.exists():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{name} did not start recording: {log.read_text()[-500:]}")
            time.sleep(0.005)
        opened_ns = time.monotonic_ns()
        time.sleep(max(0.0, opened_ns / 1e9 + offset_s - time.monotonic()))
        if proc.poll() is not None:
            raise DiedEarlyError(
                f"{name} exited {proc.returncode} before its kill point: {log.read_text()[-300:]}"
            )
        proc.send_signal(signal.SIGKILL)
        killed_ns = time.monotonic_ns()  # after kill() returned: never earlier than the death
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    done = subprocess.run(
        [sys.executable, "-m", "slipkit", "recover", str(partial)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    recovered = out / f"{name}.mcap"
    if done.returncode not in (0, 3) or not recovered.exists():
        everything = (killed_ns - opened_ns) / 1e9  # nothing recoverable: all of it is lost
        return Kill(index, offset_s, dict.fromkeys(SHORT.values(), everything), done.returncode, 0, None)
    loss: dict[str, float] = {}
    with TrialReader(recovered) as reader:
        counts = reader.message_counts()
        for topic, column in STAMPS.items():
            last = opened_ns
            if counts.get(topic):
                last = int(reader.frame(topic)[column].to_numpy().max())
            loss[SHORT[topic]] = (killed_ns - last) / 1e9
    return Kill(index, offset_s, loss, done.returncode, sum(counts.values()), recovered)


Message = tuple[str, str, bytes, int]  # topic, type, CDR bytes, stamp


def rewrite_s(messages: Sequence[Message], out: Path, interval_s: float) -> tuple[float, int]:
    """CPU seconds to write `messages` with this flush interval on a virtual clock, and the size."""
    path = out / f"rewrite-{interval_s:g}-{time.monotonic_ns()}.mcap"
    clock = [0]
    started = time.process_time()
    with TrialWriter(
        path,
        trial=TrialInfo(trial_id="rewrite"),
        config=WriterConfig(flush_interval_s=interval_s),
        monotonic_ns=lambda: clock[0],
    ) as writer:
        for topic, typename, data, stamp_ns in messages:
            clock[0] = stamp_ns
            writer.write_cdr_many(topic, typename, [data], [stamp_ns])
    cpu = time.process_time() - started
    size = path.stat().st_size
    path.unlink()
    return cpu, size


def read_messages(path: Path) -> list[Message]:
    """(topic, type, CDR bytes, stamp on a clock from 0) of every message, in log-time order."""
    with path.open("rb") as f:
        rows = [
            (channel.topic, schema.name if schema else "", message.data, message.log_time)
            for schema, channel, message in make_reader(f).iter_messages(log_time_order=True)
        ]
    t0 = rows[0][3] if rows else 0
    return [(topic, typename, data, t - t0) for topic, typename, data, t in rows]


def flush_cost(kills: Sequence[Kill], out: Path, repeats: int) -> dict[str, float | int]:
    """Old vs new flush interval over the longest recovered recording."""
    longest = max((k for k in kills if k.path is not None), key=lambda k: k.messages, default=None)
    if longest is None or longest.path is None:
        return {}
    messages = read_messages(longest.path)
    span_s = max(1e-9, messages[-1][3] / 1e9) if messages else 1e-9
    new = WriterConfig().flush_interval_s
    figures: dict[str, float | int] = {"cost_recorded_s": round(span_s, 2)}
    measured: dict[str, tuple[float, int]] = {}
    for label, interval in (("old", OLD_INTERVAL_S), ("new", new)):
        runs = [rewrite_s(messages, out, interval) for _ in range(repeats)]
        cpu, size = statistics.median(r[0] for r in runs), runs[0][1]
        measured[label] = cpu, size
        figures[f"cost_write_cpu_ms_per_recorded_s_{label}_{interval:g}s"] = round(cpu / span_s * 1e3, 3)
        figures[f"cost_file_kb_per_recorded_s_{label}_{interval:g}s"] = round(size / span_s / 1e3, 2)
    figures["cost_write_cpu_ratio_new_over_old"] = round(measured["new"][0] / measured["old"][0], 3)
    figures["cost_file_size_ratio_new_over_old"] = round(measured["new"][1] / measured["old"][1], 3)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--kills", type=int, default=20, help="kill points (default 20)")
    parser.add_argument("--seconds", type=float, default=30.0, help="length of each recording (default 30)")
    parser.add_argument("--seed", type=int, default=13, help="seed of the kill points (default 13)")
    parser.add_argument("--parallel", type=int, default=1, help="recordings side by side (default 1)")
    parser.add_argument("--repeats", type=int, default=5, help="repeats of the flush-cost rewrite")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    offsets = [rng.uniform(0.5, args.seconds - 0.5) for _ in range(args.kills)]
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        with ThreadPoolExecutor(max_workers=max(1, args.parallel)) as pool:
            runs = list(
                pool.map(lambda i: kill_with_retries(i, offsets[i], args.seconds, out), range(len(offsets)))
            )
        kills = [kill for kill, _ in runs]
        died_early = [line for _, early in runs for line in early]
        for k in kills:
            shown = "  ".join(f"{name} {s * 1e3:6.1f}" for name, s in k.loss_s.items())
            print(
                f"kill {k.index:2d} at {k.offset_s:5.2f} s: loss ms  {shown}  (recover exit {k.recover_code})"
            )
        cost = flush_cost(kills, out, args.repeats)
    worst = [k.worst_s for k in kills]
    figures: dict[str, float | int | str] = {
        "load_average": round(load, 2),
        "kills": len(kills),
        "flush_interval_s": WriterConfig().flush_interval_s,
        "loss_max_s": round(max(worst), 3),
        "loss_p50_s": round(statistics.median(worst), 3),
        "loss_p90_s": round(percentile(worst, 90), 3),
        "kills_over_promise": sum(w > PROMISE_S for w in worst),
        "recordings_that_ended_by_themselves": len(died_early),
    }
    for name in SHORT.values():
        per = [k.loss_s[name] for k in kills]
        figures[f"loss_max_s_{name}"] = round(max(per), 3)
        figures[f"loss_p50_s_{name}"] = round(statistics.median(per), 3)
    figures.update(cost)
    figures["load_average_end"] = round(os.getloadavg()[0], 2)
    report(
        f"durability ({len(kills)} SIGKILLs of {args.seconds:g} s recordings, seed {args.seed})",
        figures,
        ratio=("worst loss / 0.5 s promise", max(worst) / PROMISE_S),
        targets={"loss_max_s": "≤ 0.5 s", "kills_over_promise": "0"},
    )


if __name__ == "__main__":
    main()
