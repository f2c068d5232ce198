"""Issue 13, items 3, 4, 7 and the plan/rig-file parts of 13 and 14, replayed as a user runs them.

Every bad plan or rig file must be refused before anything starts, with one `error: …` line that
names the key, the value and its ceiling, and quickly (no plan expands without bound). Special
files are refused before they are read; plan-relative paths are relative to the plan file.

The CLI runs as subprocesses side by side, under a 4 GB address-space limit (`ulimit -v`), so a
regression that reads /dev/zero or fills a 10 TB name fails the test instead of the machine.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from maneuvers.errors import PlanError
from maneuvers.plan import load_plan
from slipkit.commands.run import SIM_START_POSE
from tests.cli import slipkit
from tests.faults.procs import WORKERS, Result, assert_clean_error
from tests.faults.test_malformed_inputs import to_toml

MEMORY_LIMIT_KB = 4 * 1024 * 1024
REFUSAL_S = 60.0  # a refusal is immediate; 1-20 s of it is importing on a loaded machine

START = [0.40, -0.30, 0.205, math.pi, 0.0, 0.0]
WORKSPACE = {"workspace_min_m": [0.2, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]}
STROKES = {"kind": "asterisk", "speeds": [0.05], "directions": [0], "stroke_length_m": 0.01}


def plan(*, rig: dict[str, Any] | None = None, maneuvers: list[dict[str, Any]] | None = None,
         **top: Any) -> dict[str, Any]:  # fmt: skip
    """A small valid plan for the simulated rig, with the given parts replaced."""
    data: dict[str, Any] = {"name": "p", "surfaces": ["planar"], "forces": [5.0]}
    data.update(top)
    data["rig"] = rig if rig is not None else {"start_pose": START, "safety": dict(WORKSPACE)}
    data["maneuvers"] = maneuvers if maneuvers is not None else [dict(STROKES)]
    return data


def with_force(force: dict[str, Any]) -> dict[str, Any]:
    return plan(rig={"start_pose": START, "safety": dict(WORKSPACE), "force": force})


@dataclass(frozen=True)
class Job:
    """One command line; `{x}` placeholders are files the fixture writes."""

    id: str
    args: tuple[str, ...]
    match: str  # in the error line
    files: dict[str, str | bytes] = field(default_factory=dict)  # name → content, under the job's dir


def dry_run(case_id: str, data: dict[str, Any], match: str, *, sim: bool = True) -> Job:
    args = ("run", "{dir}/plan.toml", "--dry-run", "--out", "{dir}/out", *(("--sim",) if sim else ()))
    return Job(case_id, args, match, {"plan.toml": to_toml(data)})


def record(case_id: str, rig_toml: str, match: str) -> Job:
    return Job(case_id, ("record", "{dir}", "--sim", "--duration", "1", "--rig", "{dir}/rig.toml"), match,
               {"rig.toml": rig_toml})  # fmt: skip


DEEP = "a = " + "[" * 5000 + "]" * 5000 + "\n"
JOBS = [
    # item 3: the approach speed is bounded by what the force limit can stop
    dry_run(
        "3-approach-0.25",
        with_force({"approach_speed_mps": 0.25}),
        "plan.rig.force.approach_speed_mps: 0.25 m/s exceeds the approach-speed ceiling 0.0191 m/s",
    ),
    dry_run(
        "3-approach-5",
        with_force({"approach_speed_mps": 5.0}),
        "plan.rig.force.approach_speed_mps: 5 m/s exceeds the approach-speed ceiling 0.0191 m/s",
    ),
    dry_run(
        "3-pid-push-0.25",
        with_force({"pid": {"output_limit_mps": 0.25, "kp_mps_per_n": 1.0}}),
        "plan.rig.force.pid.output_limit_mps: 0.25 m/s exceeds the approach-speed ceiling",
    ),
    # item 4: every limit and maneuver parameter has a ceiling
    dry_run(
        "4-speed-limit-50",
        plan(
            rig={"start_pose": START, "safety": {**WORKSPACE, "max_speed_mps": 50.0}},
            maneuvers=[{**STROKES, "speeds": [3.0]}],
        ),
        "safety.max_speed_mps: 50 m/s exceeds the ceiling 0.25 m/s",
    ),
    dry_run(
        "4-angular-500",
        plan(
            rig={"start_pose": START, "safety": {**WORKSPACE, "max_angular_speed_radps": 500.0}},
            maneuvers=[{"kind": "pendulum", "angular_speeds": [500.0], "amplitude_rad": 100.0}],
        ),
        "safety.max_angular_speed_radps: 500 rad/s exceeds the ceiling 3.14159 rad/s",
    ),
    dry_run(
        "4-workspace-1000-m",
        plan(
            rig={
                "start_pose": [0.4, -0.3, -5.0, math.pi, 0.0, 0.0],
                "safety": {"workspace_min_m": [-1000.0] * 3, "workspace_max_m": [1000.0] * 3},
            }
        ),
        "safety.workspace_min_m [-1000.0, -1000.0, -1000.0]: -1000 m lies beyond the ceiling ±1.3 m",
    ),
    dry_run(
        "4-amplitude-1e12",
        plan(maneuvers=[{"kind": "pendulum", "amplitude_rad": 1e12}]),
        "plan.maneuvers[0].amplitude_rad: 1e+12 rad exceeds the ceiling 3.14159 rad",
    ),
    dry_run(
        "4-36000-directions",
        plan(maneuvers=[{**STROKES, "directions": [i * 0.01 for i in range(36000)]}]),
        "plan.maneuvers[0].directions: 36000 directions exceed the ceiling of 360",
    ),
    dry_run(
        "4-swings-3e6",
        plan(maneuvers=[{"kind": "pendulum", "swings": 3_000_000}]),
        "plan.maneuvers[0].swings: 3000000 exceeds the ceiling of 100 swings",
    ),
    dry_run(
        "4-swings-1e11",
        plan(maneuvers=[{"kind": "pendulum", "swings": 10**11}]),
        "plan.maneuvers[0].swings: 100000000000 exceeds the ceiling of 100 swings",
    ),
    dry_run(  # 300 trials of 290 s: each under its ceiling, the campaign not
        "4-campaign-24-h",
        plan(repeats=300, maneuvers=[{"kind": "static", "hold_s": 290.0}]),
        "plan: the campaign would take 24.4 h, above the ceiling of 24 h",
    ),
    dry_run(  # no start pose: --sim uses its own, and checks the reach from it
        "4-sim-reach",
        plan(
            rig={"safety": {"workspace_min_m": [0.35, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]}},
            maneuvers=[{**STROKES, "stroke_length_m": 0.08}],
        ),
        "plan.maneuvers[0].speeds[0]: on planar: The maneuver's reach lies outside the workspace: "
        "x = 0.3200 m is below the workspace minimum 0.3500 m",
    ),
    record(
        "4-rig-file-1000-n",
        "[limits]\nmax_force_n = 1000\n",
        "limits.max_force_n: 1000 N exceeds the ceiling 10 N",
    ),
    # item 14: tracebacks instead of one line
    dry_run("14-template-attribute", plan(output={"name": "{plan.nope}"}), "'{plan.nope}' cannot be filled"),
    dry_run("14-template-index", plan(output={"name": "{index[0]}"}), "'{index[0]}' cannot be filled"),
    dry_run(
        "14-template-width",
        plan(output={"name": "{index:>10000000000000}"}),
        "'{index:>10000000000000}' cannot be filled ({index:>10000000000000} asks for 100000000000",
    ),
    dry_run(
        "14-nul-in-name",
        plan(output={"name": "a\x00{index}"}),
        "plan.output.name: trial 0's name 'a\\x000' cannot be a file name: it contains the control character",
    ),
    dry_run(
        "14-newline-in-name",
        plan(output={"name": "a\n{index}"}),
        "plan.output.name: trial 0's name 'a\\n0' cannot be a file name",
    ),
    Job(
        "14-deep-plan",
        ("run", "{dir}/plan.toml", "--dry-run"),
        "nest more than 16 levels",
        {"plan.toml": DEEP},
    ),
    record("14-deep-rig-file", DEEP, "nest more than 16 levels"),
    record("14-robot-url-5", "[robot]\nurl = 5\n", "robot.url: expected a string, got 5"),
    # item 13: bounded inputs
    Job("13-dev-zero", ("run", "/dev/zero", "--dry-run"), "/dev/zero: is a character device"),
    Job("13-fifo-plan", ("run", "{dir}/fifo", "--dry-run"), "fifo: is a FIFO (named pipe)"),
    Job(
        "13-fifo-rig-file",
        ("record", "{dir}", "--sim", "--duration", "1", "--rig", "{dir}/fifo"),
        "cannot read rig file {dir}/fifo: is a FIFO (named pipe); a rig file must be a regular file",
    ),
    Job(
        "13-directory-plan",
        ("run", "{dir}", "--dry-run"),
        "is a directory; a plan file must be a regular file",
    ),
    Job(
        "13-plan-2-mib",
        ("run", "{dir}/plan.toml", "--dry-run"),
        "larger than the 1 MiB a plan file may be (2097152 bytes)",
        {"plan.toml": b"#" * (2 << 20)},
    ),
]


#: Plans the dry run refuses in its first milliseconds: checked in-process through `load_plan` (what
#: the dry run calls; the CLI turns its `PlanError` into the one `error:` line, shown by the others).
IN_PROCESS = {
    "3-pid-push-0.25",
    "4-speed-limit-50",
    "4-angular-500",
    "4-workspace-1000-m",
    "4-amplitude-1e12",
    "4-36000-directions",
    "4-swings-3e6",
    "4-swings-1e11",
    "4-campaign-24-h",
}
CLI_JOBS = [job for job in JOBS if job.id not in IN_PROCESS]
PLAN_JOBS = [job for job in JOBS if job.id in IN_PROCESS]


def slipkit_limited(args: Sequence[str], *, cwd: Path, timeout: float) -> Result:
    """`python -m slipkit ARGS` under `ulimit -v` (set in the child's shell: no preexec_fn in a
    threaded parent)."""
    limit = ("sh", "-c", f'ulimit -v {MEMORY_LIMIT_KB} && exec "$0" "$@"')
    return slipkit(*args, cwd=cwd, timeout=timeout, prefix=limit)


@dataclass(frozen=True)
class Outcome:
    result: Result
    folder: Path


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    """Every job of `JOBS`, run side by side once."""
    root = tmp_path_factory.mktemp("issue13-plans")
    prepared: list[tuple[str, list[str], Path]] = []
    for job in CLI_JOBS:
        folder = root / job.id
        folder.mkdir()
        for name, content in job.files.items():
            path = folder / name
            if isinstance(content, bytes):
                path.write_bytes(content)
            else:
                path.write_text(content, encoding="utf-8")
        if any("{dir}/fifo" in arg for arg in job.args):
            os.mkfifo(folder / "fifo")
        prepared.append((job.id, [arg.replace("{dir}", str(folder)) for arg in job.args], folder))
    with ThreadPoolExecutor(max_workers=WORKERS) as pool:
        results = list(pool.map(lambda p: slipkit_limited(p[1], cwd=p[2], timeout=REFUSAL_S), prepared))
    return {i: Outcome(r, folder) for (i, _, folder), r in zip(prepared, results, strict=True)}


@pytest.mark.parametrize("job", PLAN_JOBS, ids=lambda j: j.id)
def test_plan_refused_at_once(job: Job, tmp_path: Path) -> None:
    path = tmp_path / "plan.toml"
    content = job.files["plan.toml"]
    assert isinstance(content, str)
    path.write_text(content, encoding="utf-8")
    started = time.monotonic()
    with pytest.raises(PlanError, match=re.escape(job.match)):
        load_plan(path, default_start_pose=SIM_START_POSE)  # as `run --sim --dry-run` loads it
    assert time.monotonic() - started < 5.0  # swings = 3e6 ran > 120 s and 4.8 GB


@pytest.mark.slow
@pytest.mark.parametrize("job", CLI_JOBS, ids=lambda j: j.id)
def test_refused_before_anything_starts(job: Job, outcomes: dict[str, Outcome]) -> None:
    outcome = outcomes[job.id]
    assert_clean_error(outcome.result, job.match.replace("{dir}", str(outcome.folder)), usage_ok=False)
    assert outcome.result.elapsed_s < REFUSAL_S
    assert not (outcome.folder / "out").exists(), "a refused plan created its output directory"
    left = sorted(p.name for p in outcome.folder.iterdir() if p.name not in job.files and p.name != "fifo")
    assert not left, f"a refused command wrote {left}"


def test_the_base_plan_is_valid(tmp_path: Path) -> None:
    """The refusals above come from the one change each makes (the base plan passes)."""
    path = tmp_path / "plan.toml"
    path.write_text(to_toml(plan()), encoding="utf-8")
    result = slipkit_limited(["run", str(path), "--sim", "--dry-run", "--out", str(tmp_path / "o")],
                             cwd=tmp_path, timeout=REFUSAL_S)  # fmt: skip
    assert result.code == 0, result
    assert "approach 0.005 m/s ≤ 0.0191 m/s" in result.out, result.out


# -- item 7: relative paths in a plan are relative to the plan file -------------------------------


def test_output_directory_is_relative_to_the_plan_file(tmp_path: Path) -> None:
    """A plan in campaigns/ with ``directory = "out"``, run from elsewhere, works in campaigns/out:
    its dry run finds the trial recorded there (and none in the current directory's out/)."""
    campaigns, elsewhere = tmp_path / "campaigns", tmp_path / "elsewhere"
    (campaigns / "out").mkdir(parents=True)
    (elsewhere / "out").mkdir(parents=True)
    path = campaigns / "plan.toml"
    hold = {"kind": "static", "hold_s": 0.3}
    path.write_text(to_toml(plan(output={"directory": "out"}, maneuvers=[hold])), encoding="utf-8")
    assert load_plan(path).output_dir == campaigns / "out"
    (campaigns / "out" / "p-000-planar-static-hold-5N-r0.mcap").write_bytes(b"recorded")
    relative = Path(os.path.relpath(path, elsewhere))  # ../campaigns/plan.toml
    result = slipkit_limited(["run", str(relative), "--sim", "--dry-run"], cwd=elsewhere, timeout=REFUSAL_S)
    assert result.code == 0, result
    # Not a trial, but in the plan's output folder: a real run would refuse it without --resume.
    assert "1 trials have a file in ../campaigns/out that is not a completed trial" in result.out, result.out
    assert not any((elsewhere / "out").iterdir())
