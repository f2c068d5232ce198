"""Sliding paths, force regulation, the arm's safety envelope and campaign plans.

* `paths`: timed velocity profiles in the fingertip (sensor) frame — asterisk strokes,
  pendulum rotations, static holds.
* `force`: the normal-force PID and the approach / settle / regulate phases.
* `surfaces`: curved-surface height feedforward and contact normal.
* `arm`: the `Arm` protocol and `UrArm` (ur-rtde control + receive); frame helpers.
* `safety`: the envelope checked every cycle (force, workspace, speeds, stops, link).
* `executor`: one maneuver on an arm, one `CycleRecord` per control cycle.
* `plan` (with `planfile`, typed TOML reads): campaign TOML → validated trial specs;
  `planrig`: a rig file under the plan's `[rig]` (`slipkit run --rig`);
  `campaign`: runs and records them; `review`: what is recorded, marked bad and left.
"""

from maneuvers.arm import Arm, ArmState, UrArm, normal_force_n, sensor_to_base
from maneuvers.campaign import (
    CampaignConfig,
    CampaignRunner,
    RigEndpoints,
    RigProvider,
    TrialReport,
    check_outputs,
    select_trials,
    trial_status,
)
from maneuvers.errors import (
    ArmConnectionError,
    ManeuverError,
    PlanError,
    SafetyError,
    TrialAbortedError,
)
from maneuvers.executor import (
    CycleRecord,
    ExecutionResult,
    ExecutorConfig,
    ManeuverExecutor,
    Outcome,
    check_maneuver,
)
from maneuvers.force import ContactPhase, ForceConfig, ForceController, ForcePid, PidConfig
from maneuvers.paths import (
    AsteriskSpec,
    Pauses,
    PendulumSpec,
    Profile,
    Segment,
    StaticSpec,
    asterisk,
    build_profile,
    pendulum,
    static_hold,
)
from maneuvers.plan import Plan, RigSettings, SurfaceSpec, TrialEstimate, TrialSpec, load_plan, parse_plan
from maneuvers.review import CampaignProgress, campaign_progress, next_trial
from maneuvers.safety import SafetyEnvelope, SafetyLimits, SafetyStatus, Violation, ViolationKind
from maneuvers.surfaces import SurfaceModel, surface_model
from schemas.vocabulary import Phase

__all__ = [
    "Arm",
    "ArmConnectionError",
    "ArmState",
    "AsteriskSpec",
    "CampaignConfig",
    "CampaignProgress",
    "CampaignRunner",
    "ContactPhase",
    "CycleRecord",
    "ExecutionResult",
    "ExecutorConfig",
    "ForceConfig",
    "ForceController",
    "ForcePid",
    "ManeuverError",
    "ManeuverExecutor",
    "Outcome",
    "Pauses",
    "PendulumSpec",
    "Phase",
    "PidConfig",
    "Plan",
    "PlanError",
    "Profile",
    "RigEndpoints",
    "RigProvider",
    "RigSettings",
    "SafetyEnvelope",
    "SafetyError",
    "SafetyLimits",
    "SafetyStatus",
    "Segment",
    "StaticSpec",
    "SurfaceModel",
    "SurfaceSpec",
    "TrialAbortedError",
    "TrialEstimate",
    "TrialReport",
    "TrialSpec",
    "UrArm",
    "Violation",
    "ViolationKind",
    "asterisk",
    "build_profile",
    "campaign_progress",
    "check_maneuver",
    "check_outputs",
    "load_plan",
    "next_trial",
    "normal_force_n",
    "parse_plan",
    "pendulum",
    "select_trials",
    "sensor_to_base",
    "static_hold",
    "surface_model",
    "trial_status",
]
