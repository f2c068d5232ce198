"""Runs a plan: each trial recorded as its own file, with /maneuver/state, and resumable.

For every surface the runner asks a `RigProvider` for the devices (a simulated rig is fixed to
one surface per process, so the CLI starts one per surface; on the real rig the provider asks
the operator to mount it), connects the arm once, and runs that surface's trials in plan order.
Each trial is a `recorder.session.RecordingSession` (TakkTile, robot state, /sync/sample) plus
one ManeuverState per control cycle, and ends with a /diagnostics entry naming the outcome.

A trial that ends early (force limit, protective stop, lost connection, no contact) is still
finished as a valid file, moved to ``OUT/aborted/``, and stops the campaign: a safety event
needs the operator. ``resume`` skips trials whose ``OUT/NAME.mcap`` exists, so rerunning picks
up at the first trial not recorded.
"""

from __future__ import annotations

import contextlib
import logging
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

from maneuvers.arm import Arm
from maneuvers.errors import ManeuverError
from maneuvers.executor import CycleRecord, ExecutionResult, ManeuverExecutor
from maneuvers.plan import Plan, SurfaceSpec, TrialSpec
from maneuvers.surfaces import surface_model
from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingSession
from recorder.sources import RobotSample, Source, TakkTileDevice
from recorder.sync import DiagnosticEntry
from recorder.trialsink import diagnostic_array
from schemas import topics
from schemas.trial import partial_path

_log = logging.getLogger(__name__)

ABORTED_DIR = "aborted"
_DIAG_OK, _DIAG_ERROR = 0, 2


class ConnectedArm(Arm, Protocol):
    """An arm the campaign can close."""

    def close(self) -> None:
        """Release the connection."""
        ...


@dataclass(frozen=True, kw_only=True)
class RigEndpoints:
    """One rig setup's devices, valid while its provider context is open."""

    robot_url: str
    takktile_url: str
    open_arm: Callable[[], ConnectedArm]  # connected control + receive
    open_takktile: Callable[[], TakkTileDevice]  # not yet connected (the session connects)
    open_robot: Callable[[], Source[RobotSample]]


RigProvider = Callable[[SurfaceSpec], contextlib.AbstractContextManager[RigEndpoints]]


@dataclass(frozen=True, kw_only=True)
class CampaignConfig:
    """Where and how a plan runs."""

    out_dir: Path
    resume: bool = False
    source: str = "recorded"  # TrialInfo.source: "recorded" or "simulated"
    recorder_rig: RigConfig = field(default_factory=RigConfig)
    git_revision: str = ""


@dataclass(frozen=True, kw_only=True)
class TrialReport:
    """What happened to one trial."""

    trial: TrialSpec
    status: str  # "recorded", "skipped", "aborted"
    path: Path | None = None
    result: ExecutionResult | None = None
    messages: dict[str, int] = field(default_factory=dict)

    @property
    def message(self) -> str:
        """One line for the terminal."""
        if self.result is None:
            return self.status
        return self.result.message


def finished_path(out_dir: Path, trial: TrialSpec) -> Path:
    """Where a completed trial's file lives."""
    return out_dir / f"{trial.name}.mcap"


def recorded(out_dir: Path, plan: Plan) -> list[TrialSpec]:
    """The plan's trials already recorded in `out_dir`."""
    return [t for t in plan.trials if finished_path(out_dir, t).exists()]


def check_outputs(plan: Plan, out_dir: Path, *, resume: bool) -> list[TrialSpec]:
    """The trials to run; raise if earlier results would be silently overwritten or mixed."""
    done = recorded(out_dir, plan)
    if done and not resume:
        raise ManeuverError(
            f"{len(done)} of {len(plan.trials)} trials are already recorded in {out_dir} "
            f"(e.g. {finished_path(out_dir, done[0]).name}); pass --resume to skip them or "
            "choose another output directory."
        )
    todo = [t for t in plan.trials if t not in done]
    stale = [t for t in todo if partial_path(finished_path(out_dir, t)).exists()]
    if stale and not resume:
        raise ManeuverError(
            f"{partial_path(finished_path(out_dir, stale[0]))} is an interrupted recording; "
            "recover it with `slipkit recover`, move it away, or pass --resume (which moves it "
            f"to {out_dir / ABORTED_DIR})."
        )
    return todo


def _set_aside(path: Path) -> Path:
    """Move a file into OUT/aborted/ under a free name."""
    folder = path.parent / ABORTED_DIR
    folder.mkdir(exist_ok=True)
    target = folder / path.name
    n = 1
    while target.exists():
        n += 1
        stem, dot, rest = path.name.partition(".")
        target = folder / f"{stem}-{n}{dot}{rest}"
    shutil.move(path, target)
    return target


class CampaignRunner:
    """Runs the pending trials of `plan`; `on_trial` hears of each one as it ends."""

    def __init__(
        self,
        plan: Plan,
        config: CampaignConfig,
        rigs: RigProvider,
        *,
        on_start: Callable[[TrialSpec], None] | None = None,
        on_trial: Callable[[TrialReport], None] | None = None,
    ) -> None:
        self.plan = plan
        self.config = config
        self.rigs = rigs
        self.on_start = on_start
        self.on_trial = on_trial

    def run(self) -> list[TrialReport]:
        """Run every pending trial; stops at the first one that ends early."""
        out = self.config.out_dir
        todo = check_outputs(self.plan, out, resume=self.config.resume)
        out.mkdir(parents=True, exist_ok=True)
        reports = [TrialReport(trial=t, status="skipped", path=finished_path(out, t))
                   for t in self.plan.trials if t not in todo]  # fmt: skip
        for report in reports:
            self._tell(report)
        for surface, trials in _by_surface(todo):
            with self.rigs(surface) as endpoints, _closing(endpoints.open_arm()) as arm:
                for trial in trials:
                    report = self._run_trial(trial, endpoints, arm)
                    reports.append(report)
                    self._tell(report)
                    if report.status != "recorded":
                        return reports
        return reports

    def _tell(self, report: TrialReport) -> None:
        if self.on_trial is not None:
            self.on_trial(report)

    def _run_trial(self, trial: TrialSpec, endpoints: RigEndpoints, arm: Arm) -> TrialReport:
        out = self.config.out_dir
        stale = partial_path(finished_path(out, trial))
        if stale.exists():
            moved = _set_aside(stale)
            _log.warning("moved the interrupted recording %s to %s", stale, moved)
        if self.on_start is not None:
            self.on_start(trial)
        session = self._session(trial, endpoints)
        session.start()
        try:
            result = self._execute(trial, arm, session)
        except BaseException:
            session.request_stop()  # Ctrl-C or a failure: still finish the file
            with contextlib.suppress(Exception):
                finished = session.stop()
                _set_aside(finished.path)
            raise
        self._note_outcome(session, result)
        finished = session.stop()
        if result.ok:
            return TrialReport(trial=trial, status="recorded", path=finished.path, result=result,
                               messages=finished.messages)  # fmt: skip
        path = _set_aside(finished.path)
        return TrialReport(trial=trial, status="aborted", path=path, result=result,
                           messages=finished.messages)  # fmt: skip

    def _session(self, trial: TrialSpec, endpoints: RigEndpoints) -> RecordingSession:
        info = replace(
            trial.info,
            started_at=datetime.now(UTC).isoformat(timespec="seconds"),
            source=self.config.source,
        )
        rig = self.config.recorder_rig.with_overrides(
            robot_url=endpoints.robot_url, takktile_url=endpoints.takktile_url
        )
        config = RecorderConfig(
            out_dir=self.config.out_dir,
            trial=info,
            rig=rig,
            git_revision=self.config.git_revision,
            configuration={"command": "run", "plan": self.plan.source, "trial": _trial_config(trial)},
        )
        return RecordingSession(config, takktile=endpoints.open_takktile, robot=endpoints.open_robot)

    def _execute(self, trial: TrialSpec, arm: Arm, session: RecordingSession) -> ExecutionResult:
        rig = self.plan.rig

        def record(r: CycleRecord) -> None:
            session.write_maneuver_state(
                phase=int(r.phase),
                stroke_index=r.stroke_index,
                stroke_direction_rad=r.stroke_direction_rad,
                commanded_twist=r.commanded_twist,
                target_force_n=r.target_force_n,
                measured_force_n=r.measured_force_n,
                stamp_ns=r.stamp_ns,
            )

        executor = ManeuverExecutor(arm, rig.executor, on_cycle=record)
        model = None
        if rig.surface_feedforward:
            model = surface_model(trial.surface.name, trial.surface.radius_m, rig.fingertip_radius_m)
        return executor.run(
            trial.profile, trial.target_force_n, start_pose=self.plan.start_pose(trial), surface=model
        )

    def _note_outcome(self, session: RecordingSession, result: ExecutionResult) -> None:
        entry = DiagnosticEntry(
            name="maneuver",
            level=_DIAG_OK if result.ok else _DIAG_ERROR,
            message=result.message,
            values=(
                ("outcome", result.outcome.value),
                ("cycles", str(result.cycles)),
                ("max_force_n", f"{result.max_force_n:.3f}"),
                ("scaled_commands", str(result.scaled_commands)),
                ("late_cycles", str(result.late_cycles)),
                ("max_cycle_gap_ms", f"{result.max_cycle_gap_s * 1e3:.1f}"),
            ),
        )
        stamp = session.clock.now_ns()
        session.write(topics.DIAGNOSTICS, diagnostic_array(session.writer, stamp, [entry]), stamp)


def _trial_config(trial: TrialSpec) -> dict[str, Any]:
    spec = trial.maneuver
    values: dict[str, Any] = {"index": trial.index, "kind": trial.kind, "surface": trial.surface.name,
                              "target_force_n": trial.target_force_n, "repeat": trial.repeat}  # fmt: skip
    for name in ("speed_mps", "stroke_length_m", "directions_deg", "accel_mps2",
                 "angular_speed_radps", "amplitude_rad", "swings", "accel_radps2", "hold_s"):  # fmt: skip
        if hasattr(spec, name):
            value = getattr(spec, name)
            values[name] = list(value) if isinstance(value, tuple) else value
    return values


def _by_surface(trials: list[TrialSpec]) -> Iterator[tuple[SurfaceSpec, list[TrialSpec]]]:
    """Consecutive runs of trials on the same surface (plans order trials by surface)."""
    group: list[TrialSpec] = []
    for trial in trials:
        if group and trial.surface != group[0].surface:
            yield group[0].surface, group
            group = []
        group.append(trial)
    if group:
        yield group[0].surface, group


@contextlib.contextmanager
def _closing(arm: ConnectedArm) -> Iterator[ConnectedArm]:
    try:
        yield arm
    finally:
        arm.close()
