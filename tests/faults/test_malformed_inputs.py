"""Malformed input for every command, run as a user runs it (`python -m slipkit …` subprocesses).

Damaged trial files (random bytes, MCAP magic + junk, valid trials truncated or with flipped bytes),
fuzzed campaign plans and absurd arguments. Every one must end in either a normal result or a clean
error: a non-zero exit, no traceback, one `error: …` line on stderr (click's `Usage: … Error: …`
block, exit 2, for pure argument-parsing errors). Files already on disk are never changed.

The subprocess count is bounded: small `max_examples`, several files per invocation where the
command takes several, and independent invocations run side by side (`slipkit_many`).
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import struct
import tempfile
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from mcap.reader import SeekingReader

from schemas import topics
from schemas.errors import SchemaMismatchError
from schemas.reader import MAGIC, TrialReader
from schemas.trial import PARTIAL_SUFFIX
from sim.launcher import find_free_host
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.faults.conftest import FRAME_ID, Trials
from tests.faults.procs import Result, assert_clean_error, digests, error_problem, slipkit, slipkit_many

# Few examples and no shrinking: every example costs several subprocesses (a failure is reported as
# found, and replayed first next time from the example database). SLIPKIT_FUZZ_EXAMPLES=50 digs deeper.
FUZZ = settings(
    max_examples=int(os.environ.get("SLIPKIT_FUZZ_EXAMPLES", "3")),
    deadline=None,
    phases=[Phase.explicit, Phase.reuse, Phase.generate],
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
PLAN_TIMEOUT_S = 30.0  # a dry run takes ~1 s; longer is a hang (a plan expanding without bound)
ARG_TIMEOUT_S = 45.0  # a refusal is instantaneous; `record`/`sim` that wrongly start take seconds

#: A small valid plan: the mutations below start from it.
PLAN: dict[str, Any] = {
    "name": "fuzz",
    "surfaces": ["planar", "sphere"],
    "forces": [5.0],
    "repeats": 1,
    "output": {"directory": "fuzz-out"},
    "rig": {
        "start_pose": [0.40, -0.30, 0.205, math.pi, 0.0, 0.0],
        "contact_gap_m": 0.005,
        "frame_rate_hz": 100.0,
        "control_rate_hz": 125.0,
        "safety": {
            "max_force_n": 10.0,
            "workspace_min_m": [0.2, -0.5, 0.17],
            "workspace_max_m": [0.6, -0.1, 0.45],
        },
        "force": {"approach_speed_mps": 0.01},
    },
    "maneuvers": [
        {
            "kind": "asterisk",
            "speeds": [0.05],
            "directions": ["primary"],
            "stroke_length_m": 0.01,
            "accel_mps2": 1.0,
            "pause_before_s": 0.5,
            "pause_after_s": 0.5,
        },
        {"kind": "pendulum", "surfaces": ["planar"], "angular_speeds": [1.0], "amplitude_rad": 0.3},
        {"kind": "static", "hold_s": 1.0},
    ],
}


# -- TOML text (tomllib reads only; this writes the plans' small subset) ---------------------------


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):  # a TOML basic string: JSON's escapes are TOML's (DEL aside)
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_value(key)


def to_toml(data: dict[str, Any], prefix: str = "") -> str:
    """Scalars first, then sub-tables, then arrays of tables (`[[…]]`)."""
    plain = {k: v for k, v in data.items() if not isinstance(v, dict) and not _table_array(v)}
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in plain.items()]
    for key, value in data.items():
        name = f"{prefix}{toml_key(key)}"
        if isinstance(value, dict):
            lines += ["", f"[{name}]", to_toml(value, name + ".")]
        elif _table_array(value):
            for item in value:
                lines += ["", f"[[{name}]]", to_toml(item, name + ".")]
    return "\n".join(lines)


def _table_array(value: object) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def key_paths(data: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every leaf of the plan, as a path of keys and list indexes."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield from key_paths(value, (*path, key))
    elif isinstance(data, list) and data and all(isinstance(v, dict) for v in data):
        for i, value in enumerate(data):
            yield from key_paths(value, (*path, i))
    else:
        yield path


def replaced(data: Any, path: tuple[Any, ...], value: Any) -> Any:
    """A deep copy of `data` with the leaf at `path` set to `value`."""
    if not path:
        return value
    copy: Any = dict(data) if isinstance(data, dict) else list(data)
    copy[path[0]] = replaced(data[path[0]], path[1:], value)
    return copy


def tables(data: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """The path of every table of the plan (where an unknown key can go)."""
    if isinstance(data, dict):
        yield path
        for key, value in data.items():
            yield from tables(value, (*path, key))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            if isinstance(value, dict):
                yield from tables(value, (*path, i))


def with_key(data: Any, path: tuple[Any, ...], key: str, value: Any) -> Any:
    if not path:
        return {**data, key: value}
    copy: Any = dict(data) if isinstance(data, dict) else list(data)
    copy[path[0]] = with_key(data[path[0]], path[1:], key, value)
    return copy


def leaf(data: Any, path: tuple[Any, ...]) -> Any:
    for part in path:
        data = data[part]
    return data


LEAVES = list(key_paths(PLAN))
TABLES = list(tables(PLAN))
NUMERIC_LEAVES = [p for p in LEAVES if isinstance(leaf(PLAN, p), int | float | list) and p[-1] != "surfaces"]
SCALARS = st.one_of(
    st.text(max_size=12),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
)
TOML_TOKENS = [
    "[", "]", "[[", "]]", "=", '"', "'", ",", ".", "\n", " ", "#", "{", "}", "name", "surfaces", "forces",
    "maneuvers", "kind", "rig", "safety", "asterisk", "planar", "5.0", "-1", "1e308", "nan", "inf", "true",
    "0x1F", "1979-05-27T07:32:00Z", '"""', "\\u00e9", "é", "\x00",
]  # fmt: skip


def wrong_type(value: Any) -> st.SearchStrategy[Any]:
    """A value of another kind than `value` (an int where a float goes is fine in TOML: excluded)."""
    if isinstance(value, bool):
        return st.one_of(st.text(max_size=5), st.lists(st.integers(), max_size=2))
    if isinstance(value, int | float):
        return st.one_of(st.text(max_size=5), st.booleans(), st.just([value]), st.just({"v": value}))
    if isinstance(value, str):
        return st.one_of(st.integers(), st.floats(allow_nan=False), st.booleans(), st.just([value]))
    return st.one_of(st.text(max_size=5), st.integers(), st.just({"x": 1}))


@st.composite
def broken_plans(draw: st.DrawFn) -> list[tuple[str, str, bool]]:
    """Four plans: (what, TOML text, must it be refused?)."""
    text = "".join(draw(st.lists(st.sampled_from(TOML_TOKENS), max_size=40)))
    path = draw(st.sampled_from(LEAVES))
    bad_type = replaced(PLAN, path, draw(wrong_type(leaf(PLAN, path))))
    where = draw(st.sampled_from(TABLES))
    key = draw(st.from_regex(r"[a-z][a-z_]{0,14}", fullmatch=True))
    unknown = with_key(PLAN, where, key + "_x", draw(SCALARS))  # `_x`: never a real key
    number_path = draw(st.sampled_from(NUMERIC_LEAVES))
    number = replaced(PLAN, number_path, draw(st.one_of(SCALARS, st.lists(SCALARS, max_size=7))))
    return [
        ("TOML-ish text", text, False),
        (f"wrong type at {path}", to_toml(bad_type), True),
        (f"unknown key {key}_x in {where}", to_toml(unknown), True),
        (f"any value at {number_path}", to_toml(number), False),
    ]


# -- damaged trial files ------------------------------------------------------------------------


@dataclass(frozen=True)
class Damaged:
    """A damaged file's bytes, shown by how they were made (failing examples print it)."""

    what: str
    data: bytes

    def __repr__(self) -> str:
        return f"<{self.what}: {len(self.data)} bytes>"


@st.composite
def damaged_batch(draw: st.DrawFn, bases: dict[str, bytes]) -> list[Damaged]:
    """Three damaged trials in random order: truncated, flipped, and junk (bytes or MCAP + bytes)."""
    name = draw(st.sampled_from(sorted(bases)))
    data = bases[name]
    cut = draw(st.integers(0, len(data) - 1))
    flipped_name = draw(st.sampled_from(sorted(bases)))
    flipped = bytearray(bases[flipped_name])
    flips = draw(
        st.lists(st.tuples(st.integers(0, len(flipped) - 1), st.integers(1, 255)), min_size=1, max_size=8)
    )
    for pos, mask in flips:
        flipped[pos] ^= mask
    junk = draw(st.binary(max_size=3000))
    junk_kind, junk_data = draw(
        st.sampled_from([("random bytes", junk), ("MCAP magic + junk", MAGIC + junk)])
    )
    batch = [
        Damaged(f"{name} cut at {cut}", data[:cut]),
        Damaged(f"{flipped_name} with {flips} xor-ed", bytes(flipped)),
        Damaged(junk_kind, junk_data),
    ]
    return draw(st.permutations(batch))


def sync_seqs(path: Path) -> list[int]:
    with TrialReader(path, require_trial=False) as reader:
        if not reader.message_counts().get(topics.SYNC_SAMPLE):
            return []
        return [int(s) for s in reader.frame(topics.SYNC_SAMPLE)["seq"].to_list()]


def check_recovered(result: Result, partial: Path) -> str | None:
    """recover: 0 or 3 with a valid prefix of the trial beside it, or a clean failure that leaves
    nothing beside it (an empty NAME.mcap would pass for a recorded trial)."""
    out = partial.with_name(partial.name.removesuffix(PARTIAL_SUFFIX))
    if result.code not in (0, 3):
        left = sorted(p.name for p in partial.parent.iterdir() if p != partial)
        return error_problem(result, usage_ok=False) or (f"a failed recovery left {left}" if left else None)
    if not out.exists():
        return f"exit {result.code} but no {out.name}"
    try:
        seqs = sync_seqs(out)
    except SchemaMismatchError:  # the damage hit the embedded definition, which recover keeps as found
        return None
    return None if seqs == list(range(len(seqs))) else f"recovered /sync/sample is not a prefix: {seqs[:20]}"


def check_ran(result: Result) -> str | None:
    """Any command on damaged input: a normal result or a clean failure."""
    if result.code == 0 and "Traceback" not in result.err:
        return None
    return error_problem(result, usage_ok=False)


@given(data=st.data())
@FUZZ
@pytest.mark.slow
def test_damaged_trial_files_never_crash_a_command(data: st.DataObject, base_trials: Trials) -> None:
    batch = data.draw(damaged_batch(base_trials), label="batch")
    with tempfile.TemporaryDirectory(prefix="slipkit-faults-") as tmp:
        root = Path(tmp)
        files = []
        for i, damaged in enumerate(batch):
            path = root / f"t{i}.mcap"
            path.write_bytes(damaged.data)
            files.append(str(path))
        partials = []
        for i, damaged in enumerate(batch):
            (root / f"rec{i}").mkdir()
            partial = root / f"rec{i}" / f"t{i}.mcap{PARTIAL_SUFFIX}"
            partial.write_bytes(damaged.data)
            partials.append(partial)
        (root / "bags").mkdir()
        before = digests([*map(Path, files), *partials])
        commands = [
            ["info", *files],
            ["label", *files],
            ["export", *files, "-o", str(root / "dataset")],
            ["view", *files, "--save", str(root / "rrd")],
            ["export-bag", *files, "-o", str(root / "bags")],
            *(["recover", str(p)] for p in partials),
        ]
        results = slipkit_many(commands)
        problems = [
            (r, check_recovered(r, Path(r.args[1])) if r.args[0] == "recover" else check_ran(r))
            for r in results
        ]
        assert digests([*map(Path, files), *partials]) == before, "a command changed its input"
    what = [d.what for d in batch]
    failed = [f"{problem}:\n{r}" for r, problem in problems if problem is not None]
    assert not failed, f"inputs {what}:\n" + "\n".join(failed)


@given(data=st.data())
@FUZZ
@pytest.mark.slow
def test_fuzzed_plans_are_refused_cleanly_by_dry_run(data: st.DataObject) -> None:
    plans = data.draw(broken_plans(), label="plans")
    with tempfile.TemporaryDirectory(prefix="slipkit-faults-") as tmp:
        paths = []
        for i, (_, text, _) in enumerate(plans):
            path = Path(tmp) / f"plan{i}.toml"
            path.write_text(text, encoding="utf-8", errors="surrogateescape")
            paths.append(path)
        before = digests(paths)
        results = slipkit_many(
            [["run", str(p), "--dry-run", "--out", str(Path(tmp) / "out")] for p in paths],
            timeout=PLAN_TIMEOUT_S,
        )
        assert digests(paths) == before
        assert not (Path(tmp) / "out").exists(), "a dry run created the output directory"
    failed = []
    for (what, text, must_fail), result in zip(plans, results, strict=True):
        problem = error_problem(result) if must_fail else check_ran(result)
        if problem is not None:
            failed.append(f"{what}: {problem}\n--- plan ---\n{text[:1500]}\n---\n{result}")
    assert not failed, "\n".join(failed)


# -- deterministic damage: known shapes --------------------------------------------------------


def test_nothing_recoverable_is_an_error_and_leaves_no_trial(tmp_path: Path, base_trials: Trials) -> None:
    """A `.partial` cut inside its first records: exit 1 with an `error:` line, and no NAME.mcap
    beside it (an empty NAME.mcap would make `slipkit run --resume` skip the trial as recorded)."""
    partial = tmp_path / f"t.mcap{PARTIAL_SUFFIX}"
    partial.write_bytes(base_trials["synthetic"][:40])
    result = slipkit("recover", str(partial))
    assert result.code == 1, result
    assert_clean_error(result, usage_ok=False)
    assert not (tmp_path / "t.mcap").exists(), "an empty trial file was left where the trial belongs"


CORRUPTIONS = ("frame-id-length", "cdr-encapsulation", "message-index-offset")


def corrupted(trial: bytes, kind: str) -> bytes:
    """One record of an uncompressed, /sync/sample-only trial damaged in place (CRCs left as written)."""
    damaged = bytearray(trial)
    frame_id = (len(FRAME_ID) + 1).to_bytes(4, "little") + FRAME_ID.encode()  # CDR string: length, text
    at = trial.index(frame_id, len(trial) // 2)  # a SyncSample's header.frame_id, mid-file
    if kind == "frame-id-length":
        damaged[at] ^= 0xF2
    elif kind == "cdr-encapsulation":
        damaged[at - 12] = 0xFF  # encapsulation (4 bytes), stamp (8 bytes), then the frame id
    else:  # a chunk index pointing its message index past the end of the file
        summary = SeekingReader(io.BytesIO(trial)).get_summary()
        assert summary is not None
        ((channel_id, offset),) = summary.chunk_indexes[-1].message_index_offsets.items()
        entry = trial.rindex(struct.pack("<HQ", channel_id, offset))
        damaged[entry + 2 : entry + 10] = struct.pack("<Q", len(trial) + 12_345)
    return bytes(damaged)


@pytest.mark.slow
def test_a_corrupt_record_is_a_clean_error(tmp_path: Path, sync_only_trial: bytes) -> None:
    """A frame-id length, a CDR encapsulation header, a message-index offset: each damaged in a file
    whose chunks are otherwise intact. Reading them is a normal result or one `error:` line."""
    paths = []
    for kind in CORRUPTIONS:
        paths.append(tmp_path / f"{kind}.mcap")
        paths[-1].write_bytes(corrupted(sync_only_trial, kind))
    files = [str(p) for p in paths]
    before = digests(paths)
    results = slipkit_many(
        [
            ["info", *files],  # it stops at the first file it cannot read: the index one is last
            ["label", *files],  # label and export skip unreadable trials and go on
            ["export", *files, "-o", str(tmp_path / "ds")],
            *(["view", f, "--save", str(tmp_path / f"{Path(f).stem}.rrd")] for f in files),
        ]
    )
    assert digests(paths) == before
    failed = [f"{p}:\n{r}" for r in results if (p := check_ran(r)) is not None]
    assert not failed, "\n".join(failed)


# -- absurd arguments and out-of-range plan values, run side by side once ------------------------


@dataclass(frozen=True)
class Case:
    """One absurd command line; `{t}` a valid trial, `{d}` an empty directory of its own, `{f}` a
    plain file, `{n}` a path that does not exist, `{p}` a valid plan, `{h}` a free loopback host."""

    id: str
    args: tuple[str, ...]
    match: str = ""  # in the error line
    may_succeed: bool = False  # a normal result is fine too; only a crash is not


def case(case_id: str, line: str, match: str = "", *, may_succeed: bool = False) -> Case:
    return Case(case_id, tuple(line.split()), match, may_succeed)


# Slow ones first (they start rigs that fail, or run into a timeout), so the others overlap them.
CASES = [
    case("record-nan-duration", "record {d} --sim --duration nan", "--duration"),
    case("record-inf-duration", "record {d} --sim --duration inf", "--duration"),
    case("sim-nan-lifetime", "sim --host {h} --lifetime-s nan", "must be"),
    case("sim-inf-lifetime", "sim --host {h} --lifetime-s inf", "must be"),
    case("sim-negative-seed", "sim --host {h} --seed -1 --lifetime-s 5", "seed"),
    case("recover-onto-itself", "recover {t} -o {t}", "itself"),
    case("recover-output-dir-missing", "recover {t} -o {n}/x.mcap"),
    case("sim-public-host", "sim --host 8.8.8.8 --lifetime-s 5", "loopback"),
    case("sim-negative-lifetime", "sim --host {h} --lifetime-s -1", "lifetime"),
    case("record-out-is-file", "record {f} --sim", "directory"),
    case("record-negative-duration", "record {d} --sim --duration -1", "--duration"),
    case("record-rate-0", "record {d} --sim --rate-hz 0 --duration 1", "rate"),
    case("record-rate-1e9", "record {d} --sim --rate-hz 1e9 --duration 1", "rate"),
    case("record-http-robot", "record {d} --robot http://127.0.0.1 --takktile takktile://sim", "ur://HOST"),
    case("record-bluetooth-tip", "record {d} --robot ur://127.0.0.1 --takktile bluetooth://tip", "TakkTile"),
    case("record-rig-is-trial", "record {d} --sim --rig {t}", "{t}"),
    case("run-plan-is-trial", "run {t} --dry-run", "plan"),
    case("run-out-is-file", "run {p} --sim --out {f}", "{f}"),
    case("label-negative-limit", "label {t} --limit -1", "limit"),
    case("export-split-2-0-0", "export {t} -o {d} --split 2,0,0", "split"),
    case("export-window-0", "export {t} -o {d} --window 0", "window"),
    case("export-window-huge", "export {t} -o {d} --window 1000000000", "window", may_succeed=True),
    case("export-window-longer-than-trials", "export {t} -o {d} --window 151", "window", may_succeed=True),
    case("export-unknown-format", "export {t} -o {d} --format xls", "format"),
    case("export-holdout-no-equals", "export {t} -o {d} --holdout surface", "KEY=VALUE"),
    case("export-output-is-trial", "export {t} -o {t}", "exists"),
    case("view-save-dir-missing", "view {t} --save {n}/x/t.rrd", "does not exist"),
    case("view-save-onto-trial", "view {t} --save {t}"),
    case("view-serve-negative", "view {t} --serve-web --serve-seconds -1", "serving"),
    case("export-bag-out-is-file", "export-bag {t} -o {f}", "{f}"),
    case("import-not-a-bag", "import {f} -o {d}", "bag"),
]


def plan_with(path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    result: dict[str, Any] = replaced(PLAN, path, value)
    return result


M0, M2, RIG = ("maneuvers", 0), ("maneuvers", 2), dict(PLAN["rig"])
#: (id, plan, what the error names): each must be refused by `run --dry-run`, which promises that
#: "every parameter is checked" before anything moves.
OUT_OF_RANGE: list[tuple[str, dict[str, Any], str]] = [
    ("billion-repeats", plan_with(("repeats",), 10**9), "plan.repeats"),
    ("negative-force", plan_with(("forces",), [-5.0]), "plan.forces[0]"),
    ("nan-force", plan_with(("forces",), [math.nan]), "plan.forces[0]"),
    ("zero-repeats", plan_with(("repeats",), 0), "plan.repeats"),
    ("negative-speed", plan_with((*M0, "speeds"), [-0.05]), "speeds[0]"),
    ("inf-stroke", plan_with((*M0, "stroke_length_m"), math.inf), "stroke_length_m"),
    ("negative-pause", plan_with((*M0, "pause_before_s"), -1.0), "pause_before_s"),
    ("astronomic-hold", plan_with((*M2, "hold_s"), 1e308), "hold_s"),
    ("frame-rate-1e9", plan_with(("rig", "frame_rate_hz"), 1e9), "frame_rate_hz"),
    ("control-rate-0", plan_with(("rig", "control_rate_hz"), 0.0), "control_rate_hz"),
    ("force-limit-1000-n", plan_with(("rig", "safety", "max_force_n"), 1000.0), "max_force_n"),
    ("start-pose-5-values", plan_with(("rig", "start_pose"), [0.4, -0.3, 0.2, 3.1, 0.0]), "start_pose"),
    ("http-robot", plan_with(("rig",), {**RIG, "robot": "http://127.0.0.1"}), "robot"),
    ("bluetooth-takktile", plan_with(("rig",), {**RIG, "takktile": "bluetooth://tip"}), "takktile"),
]


@dataclass(frozen=True)
class Outcome:
    result: Result
    values: dict[str, str]  # the placeholders of its command line
    unchanged: bool  # every file it was given is byte-identical afterwards


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    """Every out-of-range plan and every absurd command line, run side by side once."""
    root = tmp_path_factory.mktemp("args")
    trial = write_synthetic_trial(root / "t.mcap", SyntheticTrial(duration_s=1.5))
    plan = root / "p.toml"
    plan.write_text(to_toml(PLAN))
    plain = root / "notes.txt"
    plain.write_text("not a trial, a plan or a directory\n")
    runs: list[tuple[str, dict[str, str], list[str], float]] = []  # id, placeholders, command, timeout
    for name, bad_plan, _ in OUT_OF_RANGE:  # first: the billion-repeats one runs into its timeout
        path = root / f"{name}.toml"
        path.write_text(to_toml(bad_plan))
        command = ["run", str(path), "--dry-run", "--out", str(root / "plan-out")]
        runs.append((f"plan-{name}", {"p": str(path)}, command, PLAN_TIMEOUT_S))
    hosts: list[str] = []
    for c in CASES:
        (root / c.id).mkdir()
        if any("{h}" in arg for arg in c.args):  # rigs that do start must not meet each other
            hosts.append(find_free_host(first=200, skip=tuple(hosts)))
        v = {"t": str(trial), "d": str(root / c.id), "f": str(plain), "n": str(root / "missing" / c.id),
             "p": str(plan), "h": hosts[-1] if hosts else ""}  # fmt: skip
        runs.append((c.id, v, [arg.format(**v) for arg in c.args], ARG_TIMEOUT_S))
    inputs = [trial, plan, plain, *(root / f"{n}.toml" for n, _, _ in OUT_OF_RANGE)]
    before = digests(inputs)
    results = slipkit_many([cmd for _, _, cmd, _ in runs], timeout=[t for _, _, _, t in runs])
    unchanged = digests(inputs) == before
    return {i: Outcome(r, v, unchanged) for (i, v, _, _), r in zip(runs, results, strict=True)}


@pytest.mark.slow
@pytest.mark.parametrize("absurd", CASES, ids=lambda c: c.id)
def test_absurd_arguments_are_one_clean_error(absurd: Case, outcomes: dict[str, Outcome]) -> None:
    outcome = outcomes[absurd.id]
    result = outcome.result
    if not (absurd.may_succeed and result.code == 0 and "Traceback" not in result.err):
        assert_clean_error(result, absurd.match.format(**outcome.values))
    assert outcome.unchanged, "a command changed a file it was given"
    out_dir = Path(outcome.values["d"])
    assert not out_dir.is_dir() or not any(out_dir.iterdir()), (
        f"a refused command wrote into {out_dir}: {sorted(p.name for p in out_dir.iterdir())}"
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "match"), [(n, m) for n, _, m in OUT_OF_RANGE], ids=[n for n, _, _ in OUT_OF_RANGE]
)
def test_out_of_range_plan_values_are_refused_by_the_dry_run(
    name: str, match: str, outcomes: dict[str, Outcome]
) -> None:
    outcome = outcomes[f"plan-{name}"]
    assert_clean_error(outcome.result, match)
    assert outcome.unchanged


def test_the_unmodified_plan_is_valid(tmp_path: Path) -> None:
    """The fuzzing starts from a plan the dry run accepts (else every mutation fails trivially)."""
    assert tomllib.loads(to_toml(PLAN)) == PLAN
    plan = tmp_path / "p.toml"
    plan.write_text(to_toml(PLAN))
    result = slipkit("run", str(plan), "--dry-run", "--out", str(tmp_path / "out"))
    assert result.code == 0, result
    assert "nothing moved" in result.out
