"""Issue 14: contact that means contact (the zeroing, the barometer cross-check, the flags) and the
thesis `.mat` layout edge (no `data.mat` of a single window).

The in-air case itself, on the simulated rig against its ground truth, is
tests/faults/test_issue14_contact.py; these trials are written like the recorder's (synthetic.py).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import polars as pl
import pytest
import scipy.io

from labeller.config import Balance, ExportConfig, Format, LabelConfig, WindowConfig
from labeller.contact import ContactBasis
from labeller.errors import LabelConfigError
from labeller.label import label_samples
from labeller.pipeline import export_dataset
from labeller.samples import LabelledTrial, label_trial
from labeller.sources import load_trial, unit_tare_noise
from labeller.writers import MAT_SINGLE_WINDOW
from schemas.metadata import BarometerCalibration, Calibration, ContactInfo
from sim.synthetic_phases import TrialSpec, slide, static, write_trial
from tests.cli import slipkit
from tests.labeller.conftest import sample_frame, twist

T0_NS, PERIOD_NS = 1_000_000_000, 10_000_000  # the synthetic trials' first stamp and frame period
Fields = dict[str, npt.NDArray[np.generic]]


def zeroed_at(row: int) -> ContactInfo:
    """A `contact` record of a zeroing that took effect at `row`'s stamp."""
    return ContactInfo(
        rule="force_and_barometers",
        force_zeroed=True,
        zeroed_stamp_ns=T0_NS + row * PERIOD_NS,
        offset=(0.0, 0.0, 0.7, 0.0, 0.0, 0.0),
        offset_normal_n=0.7,
        rest_readings=12,
    )


UNZEROED = ContactInfo(rule="barometers", force_zeroed=False, note="no force zeroing")


def in_the_air(rows: slice) -> Callable[[Fields], None]:
    """An edit: over `rows` the barometers read noise (±1 count) while the force is unchanged (an
    unzeroed offset, as the fingertip came down from home)."""

    def edit(values: Fields) -> None:
        counts = values["pressure_zeroed_counts"].astype(np.float64)
        n = len(range(*rows.indices(counts.shape[0])))
        counts[rows] = np.round(np.random.default_rng(1).normal(0.0, 1.0, (n, 6)))
        values["pressure_zeroed_counts"] = counts

    return edit


def labelled(path: Path, config: LabelConfig | None = None) -> LabelledTrial:
    loaded = load_trial(path)
    return label_trial(loaded.samples, trial=loaded.trial, rig=loaded.rig, maneuver=loaded.maneuver,
                       label=config, contact=loaded.contact)  # fmt: skip


def statuses(trial: LabelledTrial) -> list[str]:
    return trial.frame.get_column("status").cast(pl.String).to_list()


def test_the_barometers_at_noise_mean_no_contact_whatever_the_force() -> None:
    frame = sample_frame(speed=[twist()] * 6, force_z=5.0)
    quiet = [pl.Series(f"pressure_zeroed_counts_{c}", [-100.0, 2.0, -1.0, 0.0, -3.0, -3.0]) for c in range(6)]
    frame = frame.with_columns(quiet)  # means 100, 2, 1, 0, 3, 3 counts
    out = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig())
    assert out.get_column("status").cast(pl.String).to_list() == ["ok", *["no_contact"] * 3, "ok", "ok"]
    lower = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig(barometer_noise_counts=1.5))
    assert lower.get_column("labelled").to_list() == [True, True, False, False, True, True]
    with pytest.raises(LabelConfigError, match="barometer_noise_counts must be a finite number > 0"):
        LabelConfig(barometer_noise_counts=0.0)


def test_a_sensor_noisier_at_its_tare_raises_its_noise_level() -> None:
    frame = sample_frame(speed=[twist()] * 3, force_z=5.0)
    counts = [pl.Series(f"pressure_zeroed_counts_{c}", [-4.0, -7.0, -100.0]) for c in range(6)]
    frame = frame.with_columns(counts)  # means 4, 7, 100 counts
    quiet = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig(),
                          contact=ContactBasis(tare_noise_counts=0.8))  # fmt: skip
    noisy = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig(),
                          contact=ContactBasis(tare_noise_counts=2.0))  # fmt: skip
    assert quiet.get_column("labelled").to_list() == [True, True, True]  # 3 counts: the default
    assert noisy.get_column("labelled").to_list() == [False, True, True]  # 3 x 2.0 counts
    assert "mean |zeroed counts| >= 6)" in ContactBasis(tare_noise_counts=2.0).describe(LabelConfig())


def test_the_unit_tare_noise_is_read_from_the_calibration_record() -> None:
    def barometer(row: int, column: int, noise: float | None) -> BarometerCalibration:
        return BarometerCalibration(row=row, column=column, a0=2000.0, b1=-2.4, b2=-0.9, c12=8e-4,
                                    zero_noise_counts=noise)  # fmt: skip

    record = Calibration(
        barometers=(barometer(0, 0, 1.0), barometer(0, 1, 2.0), barometer(0, 2, None), barometer(1, 0, 9.0))
    )
    assert unit_tare_noise(record, 0) == pytest.approx(1.5)  # row 0's measured ones
    assert unit_tare_noise(record, 1) == pytest.approx(9.0)
    assert unit_tare_noise(Calibration(barometers=(barometer(0, 0, None),)), 0) is None
    assert unit_tare_noise(None, 0) is None


def test_dead_barometers_do_not_hide_contact_from_the_cross_check() -> None:
    frame = sample_frame(speed=[twist()] * 3, force_z=5.0)
    frame = frame.with_columns(pl.lit(float("nan")).alias(f"pressure_zeroed_counts_{c}") for c in (1, 4))
    out = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig(), pressure_channels=(0, 2, 3, 5))
    assert out.get_column("labelled").to_list() == [True] * 3


def test_barometers_only_rule_ignores_the_force() -> None:
    frame = sample_frame(speed=[twist()] * 2, force_z=[0.2, 5.0])  # the counts press in both
    frame = frame.with_columns(pl.Series("pressure_zeroed_counts_0", [-100.0, 0.0]))
    force_too = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig())
    alone = label_samples(frame, sensor_to_tcp=(0.0,) * 6, config=LabelConfig(),
                          contact=ContactBasis("barometers"))  # fmt: skip
    assert force_too.get_column("labelled").to_list() == [False, True]
    assert alone.get_column("labelled").to_list() == [True, True]


def test_no_sample_before_the_zeroing_is_in_contact(tmp_path: Path) -> None:
    path = write_trial(tmp_path, TrialSpec(trial_id="late", phases=[static(300)], contact=zeroed_at(150)))
    trial = labelled(path)
    status = statuses(trial)
    assert status[:150] == ["no_contact"] * 150 and set(status[150:]) == {"ok"}
    assert trial.contact.rule == "force_and_barometers" and trial.contact.before_zero == 150
    assert trial.window_ends.min() == 150 and not trial.contact.flagged
    assert load_trial(path).contact == zeroed_at(150)


def test_an_old_trial_is_cross_checked_and_flagged_when_force_and_barometers_disagree(tmp_path: Path) -> None:
    """The issue's case in a trial without the record: 1.2 s pressing 5 N by the (unzeroed) force
    while the barometers read noise, then contact."""
    spec = TrialSpec(trial_id="old", phases=[static(120), static(300)], edit=in_the_air(slice(0, 120)))
    trial = labelled(write_trial(tmp_path, spec))
    assert statuses(trial)[:120] == ["no_contact"] * 120 and set(statuses(trial)[120:]) == {"ok"}
    check = trial.contact
    assert check.rule == "unrecorded" and check.before_zero == 0
    assert check.force_only == 120 and check.barometers_only == 0
    assert check.longest_force_only_s == pytest.approx(1.2) and check.flagged
    assert "force without the barometers for 1.20 s" in check.describe()
    # Shorter than contact_disagreement_s (0.5 s): counted, not flagged.
    brief = TrialSpec(trial_id="brief", phases=[static(300)], edit=in_the_air(slice(100, 140)))
    brief_path = write_trial(tmp_path, brief)
    short = labelled(brief_path).contact
    assert short.force_only == 40 and short.longest_force_only_s == pytest.approx(0.4) and not short.flagged
    assert labelled(brief_path, LabelConfig(contact_disagreement_s=0.3)).contact.flagged


def test_the_card_and_slipkit_label_say_how_contact_was_decided_and_what_is_flagged(tmp_path: Path) -> None:
    trials = tmp_path / "trials"
    trials.mkdir()
    phases = [static(150), slide(150, 0.05, 0.0), static(150)]
    write_trial(trials, TrialSpec(trial_id="a-zeroed", phases=phases, contact=zeroed_at(0)))
    write_trial(trials, TrialSpec(trial_id="b-old", phases=phases, edit=in_the_air(slice(0, 120))))
    write_trial(trials, TrialSpec(trial_id="c-recorded", phases=phases, contact=UNZEROED, seed=2))
    result = export_dataset([trials], tmp_path / "ds", ExportConfig(formats=(Format.PARQUET,)))
    card = result.card
    assert card["format_version"] == 3
    rules = {t["trial_id"]: t["contact"]["rule"] for t in card["trials"]}
    assert rules == {"a-zeroed": "force_and_barometers", "b-old": "unrecorded", "c-recorded": "barometers"}
    assert [r["rule"] for r in card["contact"]["rules"]] == ["force_and_barometers", "barometers",
                                                             "unrecorded"]  # fmt: skip
    ((flag),) = card["contact"]["flagged"]
    assert flag["trial_id"] == "b-old" and "force without the barometers for 1.2 s" in flag["reason"]
    old = next(t for t in card["trials"] if t["trial_id"] == "b-old")
    assert old["contact"]["force_only"] == 120 and old["contact"]["flagged"]
    readme = (tmp_path / "ds" / "README.md").read_text()
    assert "## Contact" in readme and "- b-old (b-old.mcap): force and barometers disagree" in readme
    assert "no contact record (force zeroing unknown)" in readme
    assert "no force zeroing: contact is decided" in readme
    assert json.loads((tmp_path / "ds" / "card.json").read_text()) == card

    proc = slipkit("label", str(trials))
    assert proc.code == 0 and "Traceback" not in proc.err, proc.err
    out = " ".join(proc.out.split())  # rich wraps long lines
    assert "contact rule │ force and barometers" in out and "contact rule │ unrecorded" in out
    assert "flagged: force and barometers disagree: force without the barometers for 1.20 s" in out
    assert "1 of 3 trials flagged: force and barometers disagree for longer than 0.5 s: b-old.mcap" in out
    assert "contact: no force zeroing: contact is decided by the barometers" in out


def test_no_data_mat_holds_a_single_window(tmp_path: Path) -> None:
    """The thesis loader fails (AxisError) on a data.mat of one window: that trial gets none, and the
    card says so; the window stays in the other formats."""
    trials = tmp_path / "trials"
    trials.mkdir()
    write_trial(trials, TrialSpec(trial_id="one", phases=[static(100)]))  # a single window: row 99
    write_trial(trials, TrialSpec(trial_id="many", phases=[static(150)]))  # 51 windows
    config = ExportConfig(balance=Balance.NONE, formats=(Format.PARQUET, Format.MAT), split=(1.0, 0.0, 0.0),
                          window=WindowConfig(length=100))  # fmt: skip
    result = export_dataset([trials], tmp_path / "ds", config)
    mats = sorted((tmp_path / "ds" / "mat").rglob("data.mat"))
    assert [p.parent.name for p in mats] == ["takktile_many"]
    assert scipy.io.loadmat(mats[0])["pressure"].shape == (51, 100, 6)
    assert result.card["mat_dropped"] == [{"trial_id": "one", "reason": MAT_SINGLE_WINDOW}]
    kept = {t["trial_id"]: sum(t["windows"].values()) for t in result.card["trials"]}
    assert kept == {"one": 1, "many": 51}  # the parquet windows keep it
    readme = (tmp_path / "ds" / "README.md").read_text()
    assert "Not in `mat/`" in readme and f"- one: {MAT_SINGLE_WINDOW}" in readme
