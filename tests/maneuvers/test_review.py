"""Trials marked bad in a campaign: not recorded, recorded again into OUT/rejected/, selections of
trials (`only`), the next trial and the campaign's progress — read from the files on disk."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import pytest

from maneuvers.campaign import (
    MANEUVER_DIAGNOSTIC,
    CampaignConfig,
    CampaignRunner,
    check_outputs,
    finished_path,
    is_recorded,
    maneuver_outcome,
    trial_status,
)
from maneuvers.errors import ManeuverError, PlanError
from maneuvers.plan import Plan, TrialSpec, parse_plan
from maneuvers.review import campaign_progress, next_trial
from recorder.sync import DiagnosticEntry
from recorder.trialsink import diagnostic_array
from schemas import topics
from schemas.metadata import RigInfo, TrialInfo
from schemas.review import mark_trial
from schemas.trial import TrialReader, TrialWriter
from schemas.writer import partial_path
from tests.conftest import SimRigPool
from tests.maneuvers.rigtools import START
from tests.maneuvers.test_campaign import _provider


def _plan(out: Path) -> Plan:
    """One short asterisk trial (one direction, a 1 cm stroke), then two holds."""
    return parse_plan({
        "name": "rv",
        "surfaces": ["planar"],
        "forces": [5.0],
        "output": {"directory": str(out)},
        "rig": {
            "start_pose": list(START),
            "safety": {"workspace_min_m": [0.2, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]},
            "force": {"approach_speed_mps": 0.01},
        },
        "maneuvers": [
            {"kind": "asterisk", "speeds": [0.05], "directions": [0], "stroke_length_m": 0.01,
             "accel_mps2": 1.0, "pause_before_s": 0.2, "pause_turn_s": 0.1, "pause_after_s": 0.2},
            {"kind": "static", "hold_s": 0.5, "repeats": 2},
        ],
    })  # fmt: skip


def completed(out: Path, trial: TrialSpec, outcome: str = "completed") -> Path:
    """A finished trial file whose /diagnostics name the maneuver's `outcome`."""
    path = finished_path(out, trial)
    with TrialWriter(path, trial=TrialInfo(trial_id=trial.name), rig=RigInfo()) as writer:
        entry = DiagnosticEntry(name=MANEUVER_DIAGNOSTIC, level=0, message="", values=(("outcome", outcome),))
        writer.write(topics.DIAGNOSTICS, diagnostic_array(writer, 1_000, [entry]), 1_000)
    return path


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_trial_marked_bad_is_not_recorded_and_the_run_says_how_to_record_it(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    first, second, third = plan.trials
    mark_trial(completed(tmp_path, first), "bad", "slid off the edge")
    completed(tmp_path, second)
    assert [trial_status(tmp_path, t) for t in plan.trials] == ["bad", "recorded", "missing"]
    assert (
        not is_recorded(tmp_path, first) and maneuver_outcome(finished_path(tmp_path, first)) == "completed"
    )
    with pytest.raises(ManeuverError) as refused:
        check_outputs(plan, tmp_path, resume=False)
    assert str(refused.value) == (
        f"{finished_path(tmp_path, first)} is marked bad (slid off the edge); record it again with "
        f"--resume (every trial not recorded) or --only {first.name}, which move the old file to "
        f"{tmp_path / 'rejected'}, or keep it: `slipkit mark {finished_path(tmp_path, first)} --good`."
    )
    assert check_outputs(plan, tmp_path, resume=True) == [first, third]
    mark_trial(finished_path(tmp_path, first), "good")
    assert trial_status(tmp_path, first) == "recorded"


def test_progress_and_next_trial_count_the_files(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    first, second, third = plan.trials
    assert next_trial(plan, tmp_path) == first
    completed(tmp_path, first)
    mark_trial(completed(tmp_path, second), "bad")
    partial_path(finished_path(tmp_path, third)).write_bytes(b"")  # an interrupted recording
    progress = campaign_progress(plan, tmp_path)
    assert (progress.total, progress.recorded, progress.bad, progress.left) == (3, 1, 1, 2)
    assert progress.recorded_names == (first.name,)
    assert progress.bad_names == (second.name,)
    assert progress.left_names == (second.name, third.name) and progress.next_name == second.name
    assert progress.time_left_s == pytest.approx(plan.estimate(second).duration_s * 2)
    assert progress.time_left_s > 2 * 0.5  # each hold lasts 0.5 s, and more with its approach
    assert next_trial(plan, tmp_path) == second
    assert trial_status(tmp_path, third) == "partial"
    completed(tmp_path, dataclasses.replace(first, name="unrelated"))  # no trial of the plan: ignored
    mark_trial(finished_path(tmp_path, second), "good")
    partial_path(finished_path(tmp_path, third)).unlink()
    completed(tmp_path, third)
    assert next_trial(plan, tmp_path) is None and campaign_progress(plan, tmp_path).time_left_s == 0.0


def test_a_selection_names_trials_the_plan_has_and_not_recorded(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    first, second, _ = plan.trials
    completed(tmp_path, second)  # the plan's other recorded trials are no concern of a selection
    assert check_outputs(plan, tmp_path, resume=False, only=(first.name,)) == [first]
    assert check_outputs(plan, tmp_path, resume=False, only=(f"{first.name}.mcap",)) == [first]
    with pytest.raises(ManeuverError) as recorded:
        check_outputs(plan, tmp_path, resume=True, only=(first.name, second.name))
    assert str(recorded.value) == (
        f"{second.name} is already recorded in {tmp_path}; `slipkit mark "
        f"{finished_path(tmp_path, second)} --bad` it to record it again."
    )
    typo = first.name.replace("translation", "translaton")
    with pytest.raises(PlanError, match=f"plan rv has no trial '{typo}'; the closest: {first.name}, "):
        check_outputs(plan, tmp_path, resume=False, only=(typo,))
    with pytest.raises(ManeuverError, match="name at least one trial"):
        CampaignConfig(out_dir=tmp_path, only=())


@pytest.mark.slow
def test_recording_a_bad_trial_again_moves_it_to_rejected(sim_rig_pool: SimRigPool, tmp_path: Path) -> None:
    rig = sim_rig_pool.get(surface="planar")
    rig.faults.reset()
    plan = _plan(tmp_path)
    first, second, _ = plan.trials
    bad = completed(tmp_path, first)
    mark_trial(bad, "bad", "slid off the edge")
    bad_bytes = digest(bad)
    other = digest(completed(tmp_path, second))
    (tmp_path / "rejected").mkdir()
    (tmp_path / "rejected" / bad.name).write_bytes(b"an earlier rejected take")  # never overwritten

    config = CampaignConfig(out_dir=tmp_path, source="simulated", only=(first.name,))
    reports = CampaignRunner(plan, config, _provider(rig)).run()
    assert [(r.trial.name, r.status) for r in reports] == [(first.name, "recorded")]  # nothing skipped

    kept = tmp_path / "rejected" / bad.name.replace(".mcap", "-2.mcap")
    assert digest(kept) == bad_bytes
    with TrialReader(kept) as reader:
        assert reader.review is not None and reader.review.note == "slid off the edge"
    assert (tmp_path / "rejected" / bad.name).read_bytes() == b"an earlier rejected take"
    with TrialReader(bad) as reader:  # the new take: unmarked, its maneuver completed
        assert reader.review is None and reader.trial.source == "simulated"
    assert trial_status(tmp_path, first) == "recorded" and digest(finished_path(tmp_path, second)) == other
    assert not (tmp_path / "aborted").exists()
    with pytest.raises(ManeuverError, match="is already recorded"):
        CampaignRunner(plan, config, _provider(rig)).run()
