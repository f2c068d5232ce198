"""Issue 13 items 6, 10, 11 and 14 (trial_id): exports that count what they read.

6. `slipkit export OUT/` read the trials `slipkit run` had set aside in OUT/aborted/;
10. NaN pressures were exported as windows of NaN (and NaN speeds blamed the window length);
11. trials of 50 Hz and 100 Hz were exported together, with no frame rate in the card;
14. a `trial_id` of the wrong type (a dict, a list) gave a traceback in export, label and view.

Each item's command is replayed as a user runs it (one batch of `slipkit` processes, run side by
side: each costs ~2 s of imports); the finer points go through the library.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import polars as pl
import pytest

from labeller.config import Balance, ExportConfig, WindowConfig
from labeller.errors import InvalidSamplesError, LabelConfigError, LabellerError, MixedRateError
from labeller.pipeline import export_dataset
from labeller.resample import resample
from labeller.samples import label_trial
from labeller.sources import SET_ASIDE_DIRS, discover, load_trial
from labeller.windows import segment_starts
from labeller.windowview import open_split
from maneuvers.campaign import ABORTED_DIR
from schemas.metadata import RigInfo, TrialInfo
from sim.synthetic_phases import TrialSpec, slide, static, trial_info, write_trial
from tests.faults.procs import Result, assert_clean_error, slipkit_many
from viewer.errors import TrialInputError
from viewer.trial_log import read_trial

Fields = dict[str, npt.NDArray[np.generic]]
SAMPLES = 450  # 250 static + 200 sliding: 351 windows of 100 samples at either rate


def trial(
    folder: Path,
    trial_id: str,
    *,
    period_ns: int = 10_000_000,
    edit: Callable[[Fields], None] | None = None,
    info: TrialInfo | None = None,
) -> Path:
    """A usable trial (pressing, then sliding) written like the recorder's, optionally edited."""
    folder.mkdir(parents=True, exist_ok=True)
    spec = TrialSpec(
        trial_id=trial_id,
        phases=[static(250), slide(200, 0.05, 0.0)],
        period_ns=period_ns,
        edit=edit,
        info=info,
    )
    return write_trial(folder, spec)


def nan_rows(
    field: str, rows: slice | list[int], columns: slice | int = slice(None)
) -> Callable[[Fields], None]:
    """An edit setting `field[rows, columns]` to NaN."""

    def edit(values: Fields) -> None:
        array = values[field].astype(np.float64)
        array[rows, columns] = math.nan
        values[field] = array

    return edit


def every_pressure_nan(values: Fields) -> None:
    for field in ("pressure_kpa", "pressure_zeroed_kpa", "pressure_zeroed_counts"):
        nan_rows(field, slice(None))(values)


def card(root: Path) -> dict[str, object]:
    loaded: dict[str, object] = json.loads((root / "card.json").read_text())
    return loaded


def trial_ids(root: Path) -> list[str]:
    return [t["trial_id"] for t in card(root)["trials"]]  # type: ignore[attr-defined]


def ok(result: Result) -> Result:
    assert result.code == 0, str(result)
    assert "Traceback" not in result.err, str(result)
    return result


def some_nans(values: Fields) -> None:
    """10 NaN pressures (on one channel), one NaN torque and one NaN position among valid samples."""
    nan_rows("pressure_zeroed_counts", slice(300, 310), 2)(values)
    nan_rows("tcp_force", [400], 5)(values)
    nan_rows("tcp_pose", [420], 0)(values)


def odd_id_trial(folder: Path, name: str, value: object) -> Path:
    """A trial whose `trial_id` record holds `value` (JSON of another type), as another writer might."""
    info = trial_info(TrialSpec(trial_id=name, phases=[]))
    object.__setattr__(info, "trial_id", value)  # the dataclass would not build it
    return trial(folder, name, info=info)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Every input of the replayed commands."""
    root = tmp_path_factory.mktemp("inputs")
    campaign = root / "campaign"  # one recorded trial, one interrupted, one refused
    trial(campaign, "recorded")
    trial(campaign / "aborted", "interrupted")
    trial(campaign / "rejected", "refused")
    trial(root / "rates", "slow", period_ns=20_000_000)
    trial(root / "rates", "fast", period_ns=10_000_000)
    return {
        "campaign": campaign,
        "nan_pressures": trial(root / "nanp", "nanp", edit=every_pressure_nan),
        "nan_speeds": trial(root / "nans", "nans", edit=nan_rows("tcp_speed", slice(None))),
        "good": trial(root / "mixed", "good"),
        "some_nans": trial(root / "mixed", "some", edit=some_nans),
        "rates": root / "rates",
        "dict_id": odd_id_trial(root / "dict", "dict", {"a": 1}),
        "list_id": odd_id_trial(root / "list", "list", ["x", "y"]),
    }


@pytest.fixture(scope="module")
def replayed(inputs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Result]:
    """The issue's commands, run once, side by side; their outputs are in `replayed["out"]`."""
    out = tmp_path_factory.mktemp("out")
    commands = {
        "export_campaign": ["export", str(inputs["campaign"]), "-o", str(out / "campaign")],
        "label": ["label", str(inputs["campaign"]), str(inputs["some_nans"])],
        "export_nan_pressures": ["export", str(inputs["nan_pressures"]), "-o", str(out / "nanp")],
        "export_rates": ["export", str(inputs["rates"]), "-o", str(out / "rates")],
        "export_resampled": [
            "export",
            str(inputs["rates"]),
            "-o",
            str(out / "resampled"),
            "--resample-hz",
            "100",
        ],
        "export_dict_id": ["export", str(inputs["dict_id"]), "-o", str(out / "dict")],
        "label_list_id": ["label", str(inputs["list_id"])],
        "view_dict_id": ["view", str(inputs["dict_id"]), "--save", str(out / "dict.rrd")],
    }
    results = slipkit_many(list(commands.values()), timeout=120.0)
    return dict(zip(commands, results, strict=True)) | {"out": Result(("out",), 0, str(out), "")}


def out_dir(replayed: dict[str, Result], name: str) -> Path:
    return Path(replayed["out"].out) / name


# -- item 6: aborted/ and rejected/ are not read unless asked ---------------------------------------


def test_item6_export_and_label_of_a_campaign_folder_leave_aborted_and_rejected_out(
    replayed: dict[str, Result],
) -> None:
    export, label = ok(replayed["export_campaign"]), ok(replayed["label"])
    assert trial_ids(out_dir(replayed, "campaign")) == ["recorded"]
    assert "left out 2 trials in aborted/ or rejected/" in export.err
    assert "trial recorded" in label.out and "interrupted" not in label.out
    assert "left out 2 trials" in label.err


def test_item6_set_aside_trials_are_read_when_asked_or_named(inputs: dict[str, Path], tmp_path: Path) -> None:
    campaign = inputs["campaign"]
    asked = export_dataset([campaign], tmp_path / "asked", ExportConfig(include_aborted=True))
    assert [t["trial_id"] for t in asked.card["trials"]] == ["interrupted", "recorded", "refused"]
    assert asked.card["config"]["include_aborted"] is True
    assert [p.name for p in discover([campaign / "aborted"])] == ["interrupted.mcap"]  # the folder named
    assert [p.name for p in discover([campaign / "rejected" / "refused.mcap"])] == ["refused.mcap"]


def test_item6_a_folder_with_only_set_aside_trials_says_so(inputs: dict[str, Path], tmp_path: Path) -> None:
    out = tmp_path / "out"
    (out / "aborted").mkdir(parents=True)
    (out / "aborted" / "t.mcap").write_bytes((inputs["campaign"] / "recorded.mcap").read_bytes())
    with pytest.raises(LabellerError, match=r"1 set aside in aborted/ or rejected/.*--include-aborted"):
        export_dataset([out], tmp_path / "ds")
    assert not (tmp_path / "ds").exists()


def test_item6_the_set_aside_folders_are_the_campaign_s() -> None:
    assert ABORTED_DIR in SET_ASIDE_DIRS and "rejected" in SET_ASIDE_DIRS


# -- item 10: non-finite values make samples invalid ------------------------------------------------


def test_item10_nan_pressures_or_speeds_fail_naming_the_cause(
    replayed: dict[str, Result], inputs: dict[str, Path], tmp_path: Path
) -> None:
    assert_clean_error(
        replayed["export_nan_pressures"],
        f"all {SAMPLES} samples of trial nanp (nanp.mcap) are invalid: non-finite pressure",
    )
    assert not out_dir(replayed, "nanp").exists()
    with pytest.raises(LabelConfigError) as speeds:
        export_dataset([inputs["nan_speeds"]], tmp_path / "speeds")
    assert f"all {SAMPLES} samples of trial nans (nans.mcap) are invalid: non-finite speed" in str(
        speeds.value
    )
    assert "shorter --window" not in str(speeds.value)
    with pytest.raises(InvalidSamplesError, match="1 of 1 trials have invalid samples and strict mode is on"):
        export_dataset([inputs["nan_pressures"]], tmp_path / "strict", ExportConfig(strict=True))
    assert not (tmp_path / "speeds").exists() and not (tmp_path / "strict").exists()


def test_item10_invalid_samples_are_counted_and_never_inside_a_window(
    inputs: dict[str, Path], tmp_path: Path
) -> None:
    folder = inputs["some_nans"].parent
    result = export_dataset(
        [folder], tmp_path / "ds", ExportConfig(balance=Balance.NONE, split=(1.0, 0.0, 0.0))
    )
    entries = {t["trial_id"]: t for t in result.card["trials"]}
    assert entries["some"]["invalid_samples"] == {
        "pressure": 10,
        "pose": 1,
        "speed": 0,
        "force": 1,
        "total": 12,
    }
    assert entries["good"]["invalid_samples"]["total"] == 0
    assert result.card["invalid_samples"]["total"] == 12
    assert (
        "invalid samples (a non-finite pressure, pose, speed or force): 12"
        in (tmp_path / "ds" / "README.md").read_text()
    )
    tensors = open_split(tmp_path / "ds", "train").windows(slice(None))
    assert len(tensors) and np.isfinite(tensors).all()
    # only rows inside kept windows are stored, so no invalid sample is
    assert np.isfinite(np.load(tmp_path / "ds" / "npy" / "train" / "samples_counts.npy")).all()
    windows = pl.read_parquet(tmp_path / "ds" / "windows" / "split=train" / "some.parquet")
    invalid_rows = {*range(300, 310), 400, 420}
    for end in windows["end_row"].to_list():
        assert not invalid_rows & set(range(end - 99, end + 1)), end
    # rows 0..299 hold windows ending at 99..299; the stretches between invalid rows are too short
    assert windows["end_row"].to_list() == list(range(99, 300))
    with pytest.raises(
        InvalidSamplesError, match=r"some.mcap: 12 of 450 samples, non-finite pressure \(10\)"
    ):
        export_dataset([folder], tmp_path / "strict", ExportConfig(strict=True))


def test_item10_label_summary_counts_invalid_samples(replayed: dict[str, Result]) -> None:
    result = ok(replayed["label"])
    lines = [" ".join(line.replace("\u2502", " ").split()) for line in result.out.splitlines()]
    assert "excluded: non finite 12" in lines
    assert "non-finite pressure 10" in lines and "non-finite force 1" in lines
    assert "frame rate 100 Hz" in lines


def test_item10_dead_barometers_are_not_invalid(inputs: dict[str, Path]) -> None:
    loaded = load_trial(inputs["good"])
    samples = loaded.samples.with_columns(
        pl.lit(math.nan).alias(f"{f}_5")
        for f in ("pressure_kpa", "pressure_zeroed_kpa", "pressure_zeroed_counts")
    )
    dead_5 = RigInfo(alive_map=(0b011111,) + (0,) * 7)
    alive = RigInfo(alive_map=(0b111111,) + (0,) * 7)
    assert label_trial(samples, trial=loaded.trial, rig=dead_5).invalid["total"] == 0
    assert label_trial(samples, trial=loaded.trial, rig=alive).invalid["pressure"] == SAMPLES


def test_item10_a_kpa_field_never_computed_is_not_invalid(inputs: dict[str, Path]) -> None:
    # a bag imported without calibration: zeroed counts, but kPa NaN throughout (recorder.bagimport)
    loaded = load_trial(inputs["good"])
    kpa = [f"{f}_{c}" for f in ("pressure_kpa", "pressure_zeroed_kpa") for c in range(6)]
    samples = loaded.samples.with_columns(pl.lit(math.nan).alias(c) for c in kpa)
    assert label_trial(samples, trial=loaded.trial, rig=loaded.rig).invalid["total"] == 0
    some = samples.with_columns(
        pl.when(pl.col("stamp_ns") == pl.col("stamp_ns").max())
        .then(math.nan)
        .otherwise(pl.col("pressure_zeroed_counts_0"))
        .alias("pressure_zeroed_counts_0")
    )
    assert label_trial(some, trial=loaded.trial, rig=loaded.rig).invalid == {
        "pressure": 1,
        "pose": 0,
        "speed": 0,
        "force": 0,
        "total": 1,
    }


# -- item 11: one frame rate per dataset ---------------------------------------------------------------


def test_item11_mixed_frame_rates_are_refused_unless_resampled(replayed: dict[str, Result]) -> None:
    mixed = replayed["export_rates"]
    assert_clean_error(mixed, "different frame rates (50 Hz: slow.mcap; 100 Hz: fast.mcap)")
    assert "--resample-hz" in mixed.err and not out_dir(replayed, "rates").exists()
    ok(replayed["export_resampled"])
    facts = card(out_dir(replayed, "resampled"))
    assert facts["frame_rate_hz"] == 100.0 and facts["window_s"] == 1.0 and facts["resampled"] is True
    assert facts["config"]["resample_hz"] == 100.0  # type: ignore[index]
    entries = {t["trial_id"]: t for t in facts["trials"]}  # type: ignore[attr-defined]
    assert entries["slow"]["frame_rate_hz"] == 50.0 and entries["fast"]["frame_rate_hz"] == 100.0
    assert entries["slow"]["samples"] == 2 * SAMPLES - 1  # 8.98 s on a 10 ms grid
    assert entries["fast"]["samples"] == SAMPLES


def test_item11_the_card_records_the_frame_rate(inputs: dict[str, Path], tmp_path: Path) -> None:
    result = export_dataset([inputs["rates"] / "slow.mcap"], tmp_path / "ds")
    assert result.card["frame_rate_hz"] == 50.0 and result.card["window_s"] == 2.0
    assert result.card["trials"][0]["frame_rate_hz"] == 50.0
    assert "frame rate 50 Hz" in (tmp_path / "ds" / "README.md").read_text()
    with pytest.raises(MixedRateError, match=r"1 s in some and 2 s in others"):
        export_dataset([inputs["rates"]], tmp_path / "mixed")


def test_item11_resampled_exports_are_reproducible(inputs: dict[str, Path], tmp_path: Path) -> None:
    config = ExportConfig(resample_hz=50.0, window=WindowConfig(length=50))
    first = export_dataset([inputs["rates"]], tmp_path / "a", config)
    export_dataset([inputs["rates"]], tmp_path / "b", config)
    files = sorted(p.relative_to(first.root) for p in first.root.rglob("*") if p.is_file())
    assert files and all(
        (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes() for f in files
    )


def test_item11_resampling_interpolates_within_segments_only() -> None:
    stamps = np.array([0, 20, 40, 60, 200, 220], dtype=np.int64) * 1_000_000  # a gap after 60 ms
    samples = pl.DataFrame(
        {
            "stamp_ns": stamps,
            "takktile_seq": np.arange(6, dtype=np.uint64),
            "robot_valid": [True, True, False, True, True, True],
            "pressure_zeroed_counts_0": [0.0, 2.0, 4.0, 6.0, 8.0, math.nan],
            "tcp_pose_3": [math.pi - 0.01, -(math.pi - 0.01), math.pi - 0.01, 0.0, 0.0, 0.0],
            **{f"tcp_pose_{i}": np.zeros(6) for i in (0, 1, 2, 4, 5)},
        }
    )
    starts = segment_starts(stamps, np.arange(6), 20e6, 1.5)
    out = resample(samples, starts, 100.0)
    got = out.frame
    assert got["stamp_ns"].to_list() == [t * 1_000_000 for t in (0, 10, 20, 30, 40, 50, 60, 200, 210, 220)]
    assert out.starts.tolist() == [True] + [False] * 6 + [True, False, False]  # the gap is kept
    counts = got["pressure_zeroed_counts_0"].to_list()
    assert counts[:8] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0]
    assert math.isnan(counts[8]) and math.isnan(counts[9])  # next to a NaN: still invalid
    # the nearer sample (the earlier one at half-way)
    assert got["robot_valid"].to_list()[:7] == [True, True, True, True, False, False, True]
    assert got["takktile_seq"].to_list()[:4] == [0, 0, 1, 1]
    # across the rotation-vector flip at pi the orientation stays near pi, not near 0
    assert abs(got["tcp_pose_3"][1]) == pytest.approx(math.pi, abs=1e-6)


# -- item 14: trial_id of the wrong type -------------------------------------------------------------


def test_item14_a_trial_id_of_the_wrong_type_is_one_error_line(replayed: dict[str, Result]) -> None:
    assert_clean_error(replayed["export_dict_id"], 'trial.trial_id must be a string, got {"a": 1}')
    assert_clean_error(replayed["label_list_id"], 'trial.trial_id must be a string, got ["x", "y"]')
    assert_clean_error(replayed["view_dict_id"], 'trial.trial_id must be a string, got {"a": 1}')


@pytest.mark.parametrize("kind", ["dict_id", "list_id"])
def test_item14_both_wrong_types_are_refused_by_the_labeller_and_the_viewer(
    inputs: dict[str, Path], kind: str
) -> None:
    with pytest.raises(LabellerError, match=r"trial\.trial_id must be a string"):
        load_trial(inputs[kind])
    with pytest.raises(TrialInputError, match=r"trial\.trial_id must be a string"):
        read_trial(inputs[kind], frames=False)
