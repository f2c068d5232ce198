"""What the console does, without the screen: one surface's rig open at a time, the jogger while
no trial runs, and the trials run through the campaign runner on the rig that is already open.

Threads: the app's own (the keys) calls the quick methods (jog, teach, mark, stop, snapshots);
the slow ones (`open_surface`, `run_trials`) go to `submit`, one at a time, on the controller's
own worker thread, which lives until `close`: the simulated rig and the detector die with the
thread that started them (PR_SET_PDEATHSIG is a thread's, not a process's), so a pool thread
that ends would take the rig with it. The
jogger's control thread and a trial's executor never drive the arm at once: the jogger is closed
before a trial and opened again after it, on the same connection. A stop from the keys reaches a
running trial through the runner's interrupt gate (`InterruptGate.post`), so it lands where a
stop signal would: never inside a write or an arm call.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from maneuvers.arm import Arm, DelegatingArm
from maneuvers.campaign import (
    FINISH_TIMEOUT_S,
    CampaignConfig,
    CampaignRunner,
    RigEndpoints,
    RigProvider,
    TrialReport,
)
from maneuvers.jog import JogConfig, Jogger, JogStatus
from maneuvers.oneoff import ManualManeuver, one_trial_plan
from maneuvers.plan import Plan, SurfaceSpec, TrialSpec, load_plan
from maneuvers.planedit import set_start_pose
from maneuvers.planrig import recorder_rig
from maneuvers.review import CampaignProgress, campaign_progress, next_trial
from maneuvers.sensor_arm import SensorArm
from recorder.ft_stream import FtStream
from recorder.rigfile import RigFile
from recorder.session import SessionStatus
from recorder.sidecar import SideConsumer
from schemas.review import mark_trial
from slipkit.errors import CliError
from slipkit.interrupts import Interrupted

if TYPE_CHECKING:
    from maneuvers.campaign import ConnectedArm
    from maneuvers.executor import CycleRecord

_log = logging.getLogger(__name__)
T = TypeVar("T")

#: How a trial stopped from the console is reported (Ctrl-C's status: the operator stopped it).
STOPPED_FROM_CONSOLE = "stopped from the console"
#: How long closing waits for a stopped trial to finish its file (the runner's own wait, and some).
CLOSE_TIMEOUT_S = FINISH_TIMEOUT_S + 10.0


class ConsoleError(CliError):
    """An action the console cannot take now (shown on its screen, not raised to the shell)."""


@dataclass(frozen=True, kw_only=True)
class ConsoleConfig:
    """Where the console's trials go and which rig it drives."""

    plan_path: Path | None  # None: the shipped demo plan, read-only (teach is refused)
    out_dir: Path
    sim: bool
    rig_file: RigFile | None = None
    git_revision: str = ""
    jog: JogConfig = field(default_factory=JogConfig)


@dataclass(frozen=True, kw_only=True)
class LastTrial:
    """The newest trial the console ran, for the keep / bad / re-record keys."""

    plan: Plan  # the plan it belongs to (a run-one's own one-trial plan)
    report: TrialReport
    verdict: str = ""  # "", "good", "bad"
    note: str = ""


class _BorrowedArm(DelegatingArm):
    """The console's arm lent to a campaign runner: its `close` keeps the connection."""

    def close(self) -> None:
        """The console closes the connection, not the runner."""


class ConsoleController:
    """The console's state and actions (see the module docstring)."""

    def __init__(
        self,
        config: ConsoleConfig,
        *,
        load: Callable[[], Plan],
        rigs: Callable[[Plan], RigProvider],
        detector: SideConsumer | None = None,
    ) -> None:
        self.config = config
        self._load = load
        self._rigs = rigs
        self.detector = detector
        self.plan = load()
        self.surface: SurfaceSpec = self.plan.trials[0].surface
        self.last: LastTrial | None = None
        self.on_trial_start: Callable[[str], None] | None = None  # the screen's log line (worker thread)
        self.busy = ""  # what the worker thread is doing ("" when idle)
        self._lock = threading.Lock()
        self._stack = contextlib.ExitStack()
        self._endpoints: RigEndpoints | None = None
        self._arm: ConnectedArm | None = None
        self._jogger: Jogger | None = None
        self._sensor: FtStream | None = None
        self._runner: CampaignRunner | None = None
        self._trial: TrialSpec | None = None
        self._progress: CampaignProgress | None = None
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="console-rig")
        self._queued = False

    # -- the plan ---------------------------------------------------------------------------
    @property
    def surfaces(self) -> list[SurfaceSpec]:
        """The plan's surfaces, in plan order."""
        seen: dict[str, SurfaceSpec] = {}
        for trial in self.plan.trials:
            seen.setdefault(trial.surface.name, trial.surface)
        return list(seen.values())

    def progress(self) -> CampaignProgress:
        """Trials recorded, marked bad and left, and the time left: read from the trial files
        once per change (a trial, a mark, a teach), not per screen refresh — reading them on
        the screen's thread would take the GIL from a recording's loop."""
        with self._lock:
            if self._progress is None:
                self._progress = campaign_progress(self.plan, self.config.out_dir)
            return self._progress

    def _changed(self) -> None:
        with self._lock:
            self._progress = None

    def describe(self, name: str | None) -> str:
        """A plan trial in a few words (#3 planar asterisk 5cmps 5N r0); "" for None."""
        trial = next((t for t in self.plan.trials if t.name == name), None)
        if trial is None:
            return ""
        force = f"{trial.target_force_n:g}N"
        return f"#{trial.index} {trial.surface.name} {trial.kind} {trial.speed_label} {force} r{trial.repeat}"

    # -- the rig -----------------------------------------------------------------------------
    def open_surface(self, name: str) -> None:
        """Close the rig of the current surface and open `name`'s (slow: the worker thread)."""
        surface = next((s for s in self.surfaces if s.name == name), None)
        if surface is None:
            raise ConsoleError(
                f"the plan has no surface {name!r} ({', '.join(s.name for s in self.surfaces)})"
            )
        with self._job(f"opening the {name} rig"):
            self._close_rig()
            self.surface = surface
            self._endpoints = self._stack.enter_context(self._rigs(self.plan)(surface))
            self._arm = self._endpoints.open_arm()
            self._start_jogger()

    @property
    def robot_url(self) -> str:
        """The open rig's robot ("" when none is open)."""
        endpoints = self._endpoints
        return endpoints.robot_url if endpoints is not None else ""

    def _start_jogger(self) -> None:
        """The jogger on the open arm; its force is the wrist sensor's when the plan regulates on
        one (the controller's CB3 estimate is too noisy to bound a 10 N limit), tared at rest."""
        assert self._arm is not None and self._endpoints is not None
        arm: Arm = self._arm
        if self._endpoints.open_wrench is not None and self.plan.rig.force_sensor == "ft300":
            self._sensor = self._endpoints.open_wrench().open()
            arm = SensorArm(arm, self._sensor)
            arm.zero_force_sensor()  # out of contact: at the opening pose, or retracted after a trial
        self._jogger = Jogger(arm, self.plan.rig.executor, self.config.jog)

    def _stop_jogger(self) -> None:
        jogger, self._jogger = self._jogger, None
        sensor, self._sensor = self._sensor, None
        try:
            if jogger is not None:
                jogger.close()
        finally:
            if sensor is not None:
                sensor.close()

    def zero_force(self) -> str:
        """Tare the force again, at rest and out of contact (the operator's word for it)."""
        with self._job("zeroing the force"):
            status = self.jog_status()
            if status is not None and status.contact:
                raise ConsoleError("the fingertip is in contact: lift it off (PgUp) before zeroing")
            self._stop_jogger()
            self._start_jogger()
        return "force zeroed at rest"

    def _close_rig(self) -> None:
        self._stop_jogger()
        arm, self._arm = self._arm, None
        if arm is not None:
            try:
                arm.close()
            except Exception as exc:  # closing a link that is gone already
                _log.warning("closing the arm: %s", exc)
        self._endpoints = None
        self._stack.close()
        self._stack = contextlib.ExitStack()

    def submit(self, job: Callable[[], T]) -> Future[T]:
        """Run a slow action on the worker thread; refused while one is queued or running."""
        with self._lock:
            if self._queued:
                raise ConsoleError(f"busy: {self.busy or 'an action is starting'}")
            self._queued = True

        def run() -> T:
            try:
                return job()
            finally:
                self._queued = False

        return self._worker.submit(run)

    def close(self, timeout_s: float = CLOSE_TIMEOUT_S) -> None:
        """Stop the arm and a running trial, let the worker finish it (its file set aside), close
        the rig (the sim rig stops) on the worker thread, then end that thread."""
        self.stop()
        deadline = time.monotonic() + timeout_s
        while self.busy and time.monotonic() < deadline:
            time.sleep(0.05)
        if self.busy:
            _log.warning("closing the rig while %s did not end", self.busy)
        try:
            self._worker.submit(self._close_rig).result(timeout=max(1.0, deadline - time.monotonic()))
        finally:
            self._worker.shutdown(wait=False, cancel_futures=True)

    # -- jogging -----------------------------------------------------------------------------
    def _require_jogger(self) -> Jogger:
        if self.busy:
            raise ConsoleError(f"busy: {self.busy}")
        if self._jogger is None:
            raise ConsoleError("no rig is open")
        return self._jogger

    def jog_hold(self, direction: tuple[float, float, float]) -> None:
        """Move along `direction` (base frame) while called again within the dead-man timeout."""
        self._require_jogger().hold(direction)

    def jog_step(self, direction: tuple[float, float, float]) -> None:
        """One small step along `direction`."""
        self._require_jogger().step(direction)

    def jog_release(self) -> None:
        if self._jogger is not None:
            self._jogger.release()

    def jog_status(self) -> JogStatus | None:
        jogger = self._jogger
        return jogger.status() if jogger is not None else None

    def stop(self) -> None:
        """Stop everything that moves: the jog, and a running trial (set aside as interrupted)."""
        jogger, runner = self._jogger, self._runner
        if jogger is not None:
            jogger.stop()
        if runner is not None:
            runner.gate.post(Interrupted(signal.SIGINT, STOPPED_FROM_CONSOLE))

    # -- teach -------------------------------------------------------------------------------
    def teach(self) -> tuple[float, ...]:
        """Store the arm's pose as the current surface's start pose, in the plan file."""
        if self.config.plan_path is None:
            raise ConsoleError("no plan file to teach into: start the console with PLAN.toml")
        status = self._require_jogger().status()
        set_start_pose(self.config.plan_path, self.surface.name, status.pose)
        self.plan = self._load()
        self.surface = next(s for s in self.surfaces if s.name == self.surface.name)
        self._changed()
        return tuple(status.pose)

    # -- trials ------------------------------------------------------------------------------
    def session_status(self) -> tuple[SessionStatus | None, CycleRecord | None, str]:
        """The running trial's recording status, its newest control cycle and its name."""
        runner, trial = self._runner, self._trial
        if runner is None:
            return None, None, ""
        session = runner.session
        return (
            (session.status() if session is not None else None),
            runner.last_cycle,
            (trial.name if trial else ""),
        )

    def run_next(self) -> list[TrialReport]:
        """The plan's next trial not yet recorded (on the open surface)."""
        trial = next_trial(self.plan, self.config.out_dir)
        if trial is None:
            raise ConsoleError("every trial of the plan is recorded")
        return self.run_trials(self.plan, (trial.name,))

    def run_one(self, maneuver: ManualManeuver) -> list[TrialReport]:
        """One maneuver with chosen parameters on the open surface, recorded as a plan's trial."""
        plan = one_trial_plan(self.plan, self.surface.name, maneuver)
        return self.run_trials(plan, tuple(t.name for t in plan.trials))

    def rerecord(self, note: str = "") -> list[TrialReport]:
        """Record the last trial again: it is marked bad (when not already) and kept in rejected/."""
        last = self._require_last()
        if last.verdict != "bad":
            self.mark(verdict="bad", note=note or "re-recorded from the console")
        return self.run_trials(last.plan, (last.report.trial.name,))

    def mark(self, *, verdict: str, note: str = "") -> None:
        """Mark the last trial good or bad (with a note) in its file's metadata."""
        last = self._require_last()
        if last.report.path is None or last.report.status != "recorded":
            raise ConsoleError(f"{last.report.trial.name} was not recorded ({last.report.status})")
        mark_trial(last.report.path, verdict, note)
        self._changed()
        self.last = dataclasses.replace(last, verdict=verdict, note=note)

    def _require_last(self) -> LastTrial:
        if self.last is None:
            raise ConsoleError("no trial recorded yet in this session")
        return self.last

    def run_trials(self, plan: Plan, names: Sequence[str]) -> list[TrialReport]:
        """Run `names` of `plan` on the open rig (slow: the worker thread); they must all be on
        the open surface."""
        trials = [t for t in plan.trials if t.name in names]
        other = [t for t in trials if t.surface.name != self.surface.name]
        if other:
            raise ConsoleError(
                f"{other[0].name} is on the {other[0].surface.name} surface; open it first (key s)"
            )
        with self._job(f"recording {names[0]}"):
            if self._arm is None:
                raise ConsoleError("no rig is open")
            self._stop_jogger()
            runner = CampaignRunner(plan, self._campaign_config(tuple(names)), self._lend_rig)
            runner.on_start = self._started
            self._runner = runner
            try:
                runner.run()
            except (Exception, Interrupted) as exc:  # the report names it; the console goes on
                _log.info("trial ended: %s", exc)
            finally:
                self._runner, self._trial = None, None
                self._changed()
                self._start_jogger()
        reports = [r for r in runner.reports if r.status != "skipped"]
        if reports:
            self.last = LastTrial(plan=plan, report=reports[-1])
        return reports

    def _started(self, trial: TrialSpec) -> None:
        self._trial = trial
        if self.on_trial_start is not None:
            self.on_trial_start(trial.name)

    def _campaign_config(self, names: tuple[str, ...]) -> CampaignConfig:
        rig_config = self.config.rig_file.config if self.config.rig_file is not None else None
        return CampaignConfig(
            out_dir=self.config.out_dir,
            resume=True,
            only=names,
            source="simulated" if self.config.sim else "recorded",
            recorder_rig=recorder_rig(self.plan, rig_config),
            git_revision=self.config.git_revision,
            detector=self.detector,
        )

    @contextlib.contextmanager
    def _lend_rig(self, surface: SurfaceSpec) -> Iterator[RigEndpoints]:
        """The runner's rig: the one open, its arm lent (the runner's close keeps it)."""
        endpoints, arm = self._endpoints, self._arm
        if endpoints is None or arm is None:
            raise ConsoleError("no rig is open")
        yield dataclasses.replace(endpoints, open_arm=lambda: _BorrowedArm(arm))

    @contextlib.contextmanager
    def _job(self, what: str) -> Iterator[None]:
        with self._lock:
            if self.busy:
                raise ConsoleError(f"busy: {self.busy}")
            self.busy = what
        try:
            yield
        finally:
            self.busy = ""


def plan_loader(plan_path: Path, *, sim: bool, rig_file: RigFile | None) -> Callable[[], Plan]:
    """Reads the plan again (after teach) the way `slipkit run` reads it."""
    from slipkit.commands.run import SIM_START_POSE, _for_sim

    def load() -> Plan:
        plan = load_plan(plan_path, default_start_pose=SIM_START_POSE if sim else None, rig_file=rig_file)
        return _for_sim(plan) if sim else plan

    return load
