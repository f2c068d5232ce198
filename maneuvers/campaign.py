"""Runs a plan: each trial recorded as its own file, with /maneuver/state, and resumable.

For every surface the runner asks a `RigProvider` for the devices (a simulated rig is fixed to
one surface per process, so the CLI starts one per surface; on the real rig the provider asks
the operator to mount it), connects the arm once, and runs that surface's trials in plan order.
Each trial is a `recorder.session.RecordingSession` (TakkTile, robot state, /sync/sample) plus
one ManeuverState per control cycle, and ends with a /diagnostics entry naming the outcome.
Its recording starts only once the arm rests at the start pose with the force zeroed (issue 14):
no sample carries the force sensor's offset, and the trial's `contact` record holds the zeroing.
A trial that ends before that (the move to the start pose failed) has no file; an error or a
stop signal there is raised as it is.

A trial counts as recorded only when ``OUT/NAME.mcap`` exists and its /diagnostics hold the
maneuver outcome ``completed``. Every other trial — ended early (force limit, protective stop,
lost connection, no contact), interrupted (Ctrl-C, SIGTERM: the CLI raises in the main thread,
the executor halts the arm), failed (disk full, a device error) — is finished as a valid file
where possible (else left ``.partial``, recoverable), moved to ``OUT/aborted/``, and stops the
campaign. ``resume`` skips the recorded trials and records the others again: a stray
``OUT/NAME.mcap`` without a completed outcome is moved to ``OUT/aborted/`` first, with a warning.

A trial whose file the operator marked bad (its `review` record, `slipkit mark --bad`) does not
count as recorded either: recording it again (``resume``, or a selection of trials, `only`) moves
its file to ``OUT/rejected/``, review and all, never over another file. A selection runs just the
named trials; the plan's other trials, recorded or not, are no concern of it, and files the named
ones left are set aside as ``resume`` would.

A stop signal must not land in the middle of a write in the main thread (it would tear the
record being serialised), of a call to the arm, nor while a trial is being finished or set
aside: the runner's `maneuvers.interrupts.InterruptGate` holds it there and raises it when that
is done (`CampaignRunner.interrupt`); a second signal (`CampaignRunner.abort`) stops waiting
for a trial to finish and leaves its ``.partial`` (in ``OUT/aborted/``).
"""

from __future__ import annotations

import contextlib
import difflib
import logging
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from maneuvers.arm import Arm
from maneuvers.errors import ManeuverError, PlanError
from maneuvers.executor import CycleRecord, ExecutionResult, ManeuverExecutor
from maneuvers.interrupts import GatedArm, InterruptGate
from maneuvers.plan import Plan, SurfaceSpec, TrialSpec
from maneuvers.sensor_arm import SensorArm
from maneuvers.surfaces import surface_model
from maneuvers.zeroing import NOTE_NOT_ZEROED, ForceZero, contact_record
from recorder.ft_stream import FtStream
from recorder.rigfile import RigConfig
from recorder.session import RecorderConfig, RecordingResult, RecordingSession
from recorder.sidecar import SideConsumer
from recorder.sources import RobotSample, Source, TakkTileDevice
from recorder.sync import DiagnosticEntry
from recorder.trialsink import diagnostic_array
from schemas import topics
from schemas.writer import partial_path

if TYPE_CHECKING:
    from schemas.metadata import Review
    from schemas.reader import TrialReader

_log = logging.getLogger(__name__)

ABORTED_DIR = "aborted"
REJECTED_DIR = "rejected"  # where a trial marked bad goes once it is recorded again
#: What `trial_status` finds for a trial in OUT/: recorded (maneuver completed, not marked bad),
#: bad (marked bad), unfinished (a file without a completed maneuver), partial (only the
#: interrupted recording's .partial), missing (no file).
TRIAL_STATUSES = ("recorded", "bad", "unfinished", "partial", "missing")
_CLOSEST = 3  # names suggested for an unknown trial name
MANEUVER_DIAGNOSTIC = "maneuver"  # the /diagnostics entry naming a trial's outcome
COMPLETED = "completed"  # its `outcome` value when the maneuver ran to its end
FINISH_TIMEOUT_S = 30.0  # for the recording loop to finish a trial's file
_DIAG_OK, _DIAG_ERROR = 0, 2
NOT_ZEROED_IN_PLAN = "the plan turns executor.zero_force_sensor off"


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
    force_url: str = ""  # the wrist sensor, when the plan regulates on one
    open_wrench: Callable[[], FtStream] | None = None  # not yet open (the trial opens it)


RigProvider = Callable[[SurfaceSpec], contextlib.AbstractContextManager[RigEndpoints]]


@dataclass(frozen=True, kw_only=True)
class CampaignConfig:
    """Where and how a plan runs."""

    out_dir: Path
    resume: bool = False
    source: str = "recorded"  # TrialInfo.source: "recorded" or "simulated"
    recorder_rig: RigConfig = field(default_factory=RigConfig)
    git_revision: str = ""
    detector: SideConsumer | None = None  # a live detector beside every trial (its owner closes it)
    only: tuple[str, ...] | None = None  # run just these trials of the plan (None: every pending one)

    def __post_init__(self) -> None:
        if self.only is not None and not self.only:
            raise ManeuverError("CampaignConfig.only: name at least one trial (None runs them all)")


@dataclass(frozen=True, kw_only=True)
class TrialReport:
    """What happened to one trial."""

    trial: TrialSpec
    status: str  # "recorded", "skipped", "aborted" (ended early or failed), "interrupted"
    path: Path | None = None
    result: ExecutionResult | None = None
    messages: dict[str, int] = field(default_factory=dict)
    error: str = ""  # what ended an aborted or interrupted trial that has no result

    @property
    def message(self) -> str:
        """One line for the terminal."""
        if self.result is not None and not self.result.ok:
            return self.result.message
        return self.error or (self.result.message if self.result is not None else self.status)


def finished_path(out_dir: Path, trial: TrialSpec) -> Path:
    """Where a completed trial's file lives."""
    return out_dir / f"{trial.name}.mcap"


def maneuver_outcome(path: Path) -> str | None:
    """The maneuver outcome a trial file records (``completed``, ``force_limit``, ...), or None
    when it records none or cannot be read."""
    return _read_trial(path)[0]


def review_of(path: Path) -> Review | None:
    """The operator's review of a trial file (None: never marked, or unreadable)."""
    return _read_trial(path)[1]


def _read_trial(path: Path) -> tuple[str | None, Review | None]:
    """A trial file's maneuver outcome and review, in one read."""
    from schemas.reader import TrialReader  # polars: only a run that meets a trial file reads one

    try:
        with TrialReader(path) as reader:
            return _outcome(reader), _review(reader)
    except Exception as exc:  # a damaged or foreign file records no outcome we can trust
        _log.info("%s: no maneuver outcome read (%s)", path, exc)
        return None, None


def _outcome(reader: TrialReader) -> str | None:
    outcome: str | None = None
    if topics.DIAGNOSTICS not in reader.channels:
        return None
    for _, array in reader.messages(topics.DIAGNOSTICS):
        for status in array.status:
            if status.name == MANEUVER_DIAGNOSTIC:
                outcome = {kv.key: kv.value for kv in status.values}.get("outcome")
    return outcome


def _review(reader: TrialReader) -> Review | None:
    from schemas.errors import MetadataError

    try:
        return reader.review
    except MetadataError as exc:  # unreadable: as if unmarked (`slipkit info` names the fault)
        _log.warning("%s: ignoring its review: %s", reader.path, exc)
        return None


def trial_status(out_dir: Path, trial: TrialSpec) -> str:
    """What `out_dir` holds of `trial`: one of TRIAL_STATUSES (reads its file once)."""
    path = finished_path(out_dir, trial)
    if path.is_file():
        outcome, review = _read_trial(path)
        if review is not None and review.bad:
            return "bad"
        return "recorded" if outcome == COMPLETED else "unfinished"
    if path.exists():  # a directory in the trial's place: not recorded
        return "unfinished"
    return "partial" if partial_path(path).exists() else "missing"


def is_recorded(out_dir: Path, trial: TrialSpec) -> bool:
    """Whether `trial` is recorded: its file is in `out_dir`, its maneuver completed and it is not
    marked bad."""
    return trial_status(out_dir, trial) == "recorded"


def is_marked_bad(out_dir: Path, trial: TrialSpec) -> bool:
    """Whether `trial`'s file in `out_dir` is marked bad (`slipkit mark --bad`)."""
    return trial_status(out_dir, trial) == "bad"


def recorded(out_dir: Path, plan: Plan) -> list[TrialSpec]:
    """The plan's trials already recorded in `out_dir` (see `is_recorded`)."""
    return [t for t in plan.trials if is_recorded(out_dir, t)]


def select_trials(plan: Plan, names: tuple[str, ...]) -> list[TrialSpec]:
    """The plan's trials named (a trailing `.mcap` allowed), in plan order; PlanError naming the
    closest names for one the plan lacks."""
    by_name = {t.name: t for t in plan.trials}
    wanted = {n.removesuffix(".mcap") for n in names}
    unknown = sorted(wanted - by_name.keys())
    if unknown:
        closest = difflib.get_close_matches(unknown[0], list(by_name), n=_CLOSEST, cutoff=0.0)
        raise PlanError(
            f"plan {plan.name} has no trial {unknown[0]!r}; the closest: {', '.join(closest) or 'none'} "
            "(`slipkit run PLAN --dry-run` lists them all)"
        )
    return [t for t in plan.trials if t.name in wanted]


def check_outputs(
    plan: Plan, out_dir: Path, *, resume: bool, only: tuple[str, ...] | None = None
) -> list[TrialSpec]:
    """The trials to run; raise if earlier results would be silently overwritten or mixed.

    With `only`, just those trials (none of them may be recorded already); their files in OUT/ are
    set aside by the run, as with `resume`."""
    if only is not None:
        return _check_selection(plan, out_dir, only)
    status = {t.name: trial_status(out_dir, t) for t in plan.trials}
    done = [t for t in plan.trials if status[t.name] == "recorded"]
    todo = [t for t in plan.trials if status[t.name] != "recorded"]
    bad = [t for t in todo if status[t.name] == "bad"]
    stray = [t for t in todo if status[t.name] == "unfinished"]
    if bad and not resume:
        raise ManeuverError(_marked_bad_line(out_dir, bad[0], len(bad)))
    if done and not resume:
        raise ManeuverError(
            f"{len(done)} of {len(plan.trials)} trials are already recorded in {out_dir} "
            f"(e.g. {finished_path(out_dir, done[0]).name}); pass --resume to skip them or "
            "choose another output directory."
        )
    if stray and not resume:
        raise ManeuverError(
            f"{finished_path(out_dir, stray[0])} records no completed maneuver (an interrupted "
            f"trial?); pass --resume, which moves it to {out_dir / ABORTED_DIR} and records the "
            "trial again, or choose another output directory."
        )
    stale = [t for t in todo if partial_path(finished_path(out_dir, t)).exists()]
    if stale and not resume:
        raise ManeuverError(
            f"{partial_path(finished_path(out_dir, stale[0]))} is an interrupted recording; "
            "recover it with `slipkit recover`, move it away, or pass --resume (which moves it "
            f"to {out_dir / ABORTED_DIR})."
        )
    return todo


def _marked_bad_line(out_dir: Path, trial: TrialSpec, count: int) -> str:
    path = finished_path(out_dir, trial)
    review = review_of(path)
    note = f" ({review.note})" if review is not None and review.note else ""
    others = f" (and {count - 1} more)" if count > 1 else ""
    return (
        f"{path} is marked bad{note}{others}; record it again with --resume (every trial not "
        f"recorded) or --only {trial.name}, which move the old file to {out_dir / REJECTED_DIR}, "
        f"or keep it: `slipkit mark {path} --good`."
    )


def _check_selection(plan: Plan, out_dir: Path, only: tuple[str, ...]) -> list[TrialSpec]:
    """The selected trials; ManeuverError if one of them is recorded (and not marked bad)."""
    chosen = select_trials(plan, only)
    for trial in chosen:
        if is_recorded(out_dir, trial):
            path = finished_path(out_dir, trial)
            raise ManeuverError(
                f"{trial.name} is already recorded in {out_dir}; `slipkit mark {path} --bad` it to "
                "record it again."
            )
    return chosen


def _set_trial_aside(out_dir: Path, trial: TrialSpec) -> Path | None:
    """Move whatever file `trial` left in `out_dir` (finished or `.partial`) to OUT/aborted/;
    where the first one is now (None: there was none)."""
    final = finished_path(out_dir, trial)
    kept: Path | None = None
    for path in (final, partial_path(final)):
        if not path.exists():
            continue
        try:
            moved = _set_aside(path)
        except OSError as exc:  # e.g. no room for the aborted/ folder on a full disk
            _log.warning("could not move %s to %s: %s", path, out_dir / ABORTED_DIR, exc)
            moved = path
        kept = kept or moved
    return kept


def _set_aside(path: Path, into: str = ABORTED_DIR) -> Path:
    """Move a file into OUT/aborted/ (or `into`) under a free name."""
    folder = path.parent / into
    folder.mkdir(exist_ok=True)
    target = folder / path.name
    stem, mcap, rest = path.name.rpartition(".mcap")  # trial names hold dots (2.5N)
    n = 1
    while target.exists():
        n += 1
        target = folder / (f"{stem}-{n}{mcap}{rest}" if mcap else f"{path.name}-{n}")
    shutil.move(path, target)
    return target


class CampaignRunner:
    """Runs the pending trials of `plan` (or those `config.only` selects); `on_trial` hears of each
    one as it ends (`reports` holds them all, also when `run` raises; a selection reports no
    skipped trials)."""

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
        self.reports: list[TrialReport] = []
        self.gate = InterruptGate()
        #: The running trial's recording and the executor's newest cycle, for a live display
        #: (the operator's console reads them from its own thread; each is one reference).
        self.recording: _Recording | None = None
        self.last_cycle: CycleRecord | None = None
        self._aborting = False

    # -- signals (called from the CLI's handler, in the main thread) -------------------------
    @property
    def session(self) -> RecordingSession | None:
        """The running (or last) trial's recording session, once it started."""
        recording = self.recording
        return recording.session if recording is not None else None

    def interrupt(self, exc: BaseException) -> None:
        """A stop signal: raise `exc` in the running trial (the executor halts the arm and the
        trial is set aside) or, while the trial's file is written or finished, right after."""
        self.gate.interrupt(exc)

    def abort(self) -> None:
        """A second stop signal: stop waiting for the trial's file to finish (its `.partial` is
        set aside, recoverable)."""
        self._aborting = True

    # -- running ---------------------------------------------------------------------------
    def run(self) -> list[TrialReport]:
        """Run every pending trial; stops at the first one that does not complete."""
        out = self.config.out_dir
        todo = check_outputs(self.plan, out, resume=self.config.resume, only=self.config.only)
        out.mkdir(parents=True, exist_ok=True)
        self._clear_way(todo)
        pending = {t.name for t in todo}
        self.reports = [TrialReport(trial=t, status="skipped", path=finished_path(out, t))
                        for t in self.plan.trials if t.name not in pending]  # fmt: skip
        if self.config.only is not None:  # the others were not asked for, recorded or not
            self.reports = []
        for report in self.reports:
            self._tell(report)
        for surface, trials in _by_surface(todo):
            with self.rigs(surface) as endpoints, self._connected(endpoints) as arm:
                for trial in trials:
                    report = self._run_trial(trial, endpoints, arm)
                    self.reports.append(report)
                    self._tell(report)
                    self.gate.release()  # a signal during the trial's finish: stop now
                    if report.status != "recorded":
                        return self.reports
        return self.reports

    @contextlib.contextmanager
    def _connected(self, endpoints: RigEndpoints) -> Iterator[Arm]:
        """The rig's arm, every call run whole (`GatedArm`); closed at the end, also when a
        signal comes while it closes (it is raised once the link is shut)."""
        arm = endpoints.open_arm()
        try:
            yield GatedArm(arm, self.gate)
        finally:
            with self.gate.hold():
                arm.close()

    def _tell(self, report: TrialReport) -> None:
        if self.on_trial is not None:
            self.on_trial(report)

    def _clear_way(self, todo: list[TrialSpec]) -> None:
        """Move the files of trials to record again out of OUT/ (check_outputs allowed it)."""
        out = self.config.out_dir
        for trial in todo:
            final = finished_path(out, trial)
            stale = partial_path(final)
            if final.is_file() and is_marked_bad(out, trial):
                moved = _set_aside(final, REJECTED_DIR)
                _log.warning("%s is marked bad: moved it to %s; the trial is recorded again", final, moved)
            elif final.exists():
                moved = _set_aside(final)
                _log.warning(
                    "%s records no completed maneuver: moved it to %s; the trial is recorded again",
                    final,
                    moved,
                )
            if stale.exists():
                moved = _set_aside(stale)
                _log.warning("moved the interrupted recording %s to %s", stale, moved)

    def _run_trial(self, trial: TrialSpec, endpoints: RigEndpoints, arm: Arm) -> TrialReport:
        if self.on_start is not None:
            self.on_start(trial)
        sensor = self._open_sensor(endpoints)
        try:
            return self._run_maneuver(
                trial, endpoints, arm if sensor is None else SensorArm(arm, sensor), sensor
            )
        finally:
            if sensor is not None:  # idempotent: a session that started has closed it
                sensor.close()

    def _run_maneuver(
        self, trial: TrialSpec, endpoints: RigEndpoints, arm: Arm, sensor: FtStream | None
    ) -> TrialReport:
        recording = _Recording(lambda zero: self._session(trial, endpoints, zero, sensor))
        self.recording, self.last_cycle = recording, None
        result: ExecutionResult | None = None
        try:
            result = self._execute(trial, arm, recording)
            session = recording.session
            if session is None:  # ended before the recording began (the move to the start pose)
                return TrialReport(trial=trial, status="aborted", result=result)
            with self.gate.hold(release=False):
                self._note_outcome(session, _outcome_entry(result))
                finished = self._finish(session)
        except BaseException as exc:  # Ctrl-C, SIGTERM, a failure: set the trial aside, go on up
            with self.gate.hold(release=False):
                if not isinstance(exc, Exception):
                    self._stop_arm(arm)
                if recording.session is None:  # nothing recorded: the error as it is
                    raise
                report = self._abandon(trial, recording.session, result, exc)
            self.reports.append(report)
            self._tell(report)
            raise
        with self.gate.hold(release=False):
            if result.ok and finished.complete:
                return TrialReport(trial=trial, status="recorded", path=finished.path, result=result,
                                   messages=finished.messages)  # fmt: skip
            path = _set_trial_aside(self.config.out_dir, trial)
            return TrialReport(trial=trial, status="aborted", path=path, result=result,
                               messages=finished.messages)  # fmt: skip

    def _stop_arm(self, arm: Arm) -> None:
        """After a signal, stop the arm once more (speed commands and moves): the executor halts
        it when the signal lands in its control loop, but not when it lands in an early end's own
        retract or move back."""
        decel = self.plan.rig.executor.stop_decel_mps2
        for stop in (arm.stop, arm.stop_move):
            try:
                stop(decel)
            except Exception as exc:  # the executor's halt has tried the other way already
                _log.warning("stopping the arm after the interrupt failed: %s", exc)

    def _finish(self, session: RecordingSession) -> RecordingResult:
        """Let the loop finish the trial's file; on `abort()` (or when it takes too long) stop
        waiting and leave the `.partial`. Raises the session's error."""
        session.request_stop()
        deadline = time.monotonic() + FINISH_TIMEOUT_S
        while not session.wait(0.05):
            if self._aborting or time.monotonic() > deadline:
                return session.abort()
        return session.stop()

    def _abandon(
        self, trial: TrialSpec, session: RecordingSession, result: ExecutionResult | None, exc: BaseException
    ) -> TrialReport:
        """The trial was interrupted or failed: note why in the file, finish it if possible (else
        leave it `.partial`) and move it to OUT/aborted/ — unless its maneuver had completed and
        its file is finished, when it is recorded."""
        interrupted = not isinstance(exc, Exception)
        why = str(exc) or type(exc).__name__
        if result is None and session.running:
            entry = DiagnosticEntry(
                name=MANEUVER_DIAGNOSTIC,
                level=_DIAG_ERROR,
                message=f"Interrupted: {why}." if interrupted else f"Failed: {why}",
                values=(("outcome", "interrupted" if interrupted else "error"),),
            )
            with contextlib.suppress(Exception):  # a writer that failed cannot take it
                self._note_outcome(session, entry)
        finished: RecordingResult | None = None
        try:
            finished = self._finish(session)
        except Exception as err:  # the session's own error: `exc`, or what followed from it
            _log.debug("finishing %s after %r: %s", trial.name, exc, err)
        messages = finished.messages if finished is not None else {}
        if result is not None and result.ok and finished is not None and finished.complete:
            return TrialReport(trial=trial, status="recorded", path=finished.path, result=result,
                               messages=messages)  # fmt: skip
        final = finished_path(self.config.out_dir, trial)
        left = next((p for p in (final, partial_path(final)) if p.exists()), None)
        path = _set_trial_aside(self.config.out_dir, trial)
        if left is not None and path is not None:  # the message names where the file is now
            why = why.replace(str(left), str(path))
        return TrialReport(trial=trial, status="interrupted" if interrupted else "aborted", path=path,
                           result=result, messages=messages, error=why)  # fmt: skip

    def _open_sensor(self, endpoints: RigEndpoints) -> FtStream | None:
        """The trial's wrist sensor, open, when the plan regulates on one (the session closes it)."""
        if self.plan.rig.force_sensor != "ft300":
            return None
        if endpoints.open_wrench is None:
            raise PlanError(
                "plan.rig.force_sensor: the plan regulates on the FT300 but the rig has none; set "
                '[rig.force_sensor] url = "ft300+serial:///dev/ttyUSB0" or "ft300+urcap://ROBOT_IP"'
            )
        return endpoints.open_wrench().open()

    def _session(
        self, trial: TrialSpec, endpoints: RigEndpoints, zero: ForceZero | None, sensor: FtStream | None
    ) -> RecordingSession:
        info = replace(
            trial.info,
            started_at=datetime.now(UTC).isoformat(timespec="seconds"),
            source=self.config.source,
        )
        rig = self.config.recorder_rig.with_overrides(
            robot_url=endpoints.robot_url, takktile_url=endpoints.takktile_url
        )
        if sensor is not None:
            rig = rig.with_overrides(
                force_source="ft300", force_url=endpoints.force_url, force_mount=sensor.mount
            )
        contact = contact_record(zero, why_not=f"{NOT_ZEROED_IN_PLAN}: {NOTE_NOT_ZEROED}")
        _log.info("%s: %s", trial.name, contact.note)
        config = RecorderConfig(
            out_dir=self.config.out_dir,
            trial=info,
            rig=rig,
            git_revision=self.config.git_revision,
            configuration={"command": "run", "plan": self.plan.source, "trial": _trial_config(trial)},
            contact=contact,
            detector=self.config.detector,
        )
        return RecordingSession(
            config, takktile=endpoints.open_takktile, robot=endpoints.open_robot, wrench=sensor
        )

    def _execute(self, trial: TrialSpec, arm: Arm, recording: _Recording) -> ExecutionResult:
        """The maneuver; its recording starts once the arm rests at the start pose with the force
        zeroed (`ManeuverExecutor.run`'s `on_ready`), so no sample predates the zeroing."""
        rig = self.plan.rig

        def record(r: CycleRecord) -> None:
            self.last_cycle = r
            session = recording.session
            if session is None:  # the move to the start pose and the zeroing: before the trial
                return
            with self.gate.hold():  # a signal here would tear the record being written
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
            trial.profile,
            trial.target_force_n,
            start_pose=self.plan.start_pose(trial),
            surface=model,
            on_ready=recording.start,
        )

    def _note_outcome(self, session: RecordingSession, entry: DiagnosticEntry) -> None:
        stamp = session.clock.now_ns()
        session.write(topics.DIAGNOSTICS, diagnostic_array(session.writer, stamp, [entry]), stamp)


class _Recording:
    """A trial's recording session, created and started when the executor is ready for it."""

    def __init__(self, make: Callable[[ForceZero | None], RecordingSession]) -> None:
        self._make = make
        self.session: RecordingSession | None = None  # set once started

    def start(self, zero: ForceZero | None) -> None:
        """Start recording (the session's own clean-up runs when it cannot start)."""
        session = self._make(zero)
        session.start()
        self.session = session


def _outcome_entry(result: ExecutionResult) -> DiagnosticEntry:
    """The /diagnostics entry naming how the maneuver ended (`maneuver_outcome` reads it)."""
    return DiagnosticEntry(
        name=MANEUVER_DIAGNOSTIC,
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
