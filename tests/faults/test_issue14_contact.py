"""Issue 14, item 1: samples in the air were labelled "static, in contact".

The first trial on each surface of the demo campaign began with ~1.2 s recorded while the arm moved
down from home to the start pose: the force sensor's offset (~0.7 N, not yet zeroed) passed the
0.5 N contact gate while the barometers read noise, so no-slip windows ended in the air.

Reproduced with a one-trial campaign on a reset simulated rig (arm at home, the sensor's zero
reference dropped, as on the demo's first trial), its exported windows checked against the rig's
ground truth (the world feed: whether the fingertip touches the surface, on this machine's clock).
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl
import pytest

from labeller.config import Balance, ExportConfig, Format, WindowConfig
from labeller.pipeline import export_dataset
from maneuvers.arm import UrArm
from maneuvers.campaign import CampaignConfig, CampaignRunner, ConnectedArm, RigEndpoints, TrialReport
from maneuvers.plan import SurfaceSpec, parse_plan
from schemas.trial import TrialReader
from sim.feed import WorldSample
from sim.launcher import SimRig
from slipkit.devices import open_robot, open_takktile
from tests.conftest import SimRigPool
from tests.maneuvers.rigtools import rig_ft300

pytestmark = pytest.mark.slow

START = [0.40, -0.30, 0.205, 3.141592653589793, 0.0, 0.0]  # 5 mm above the surface, 45 mm below home
AROUND_NS = 50_000_000  # a sample is in the air if the world says so within 50 ms either side
NOISE_COUNTS = 3.0  # the labeller's barometer noise level (mean |zeroed counts|)
PLAN = {
    "name": "air",
    "surfaces": ["planar"],
    "forces": [5.0],
    "rig": {
        "start_pose": START,
        "contact_gap_m": 0.005,
        "safety": {"workspace_min_m": [0.2, -0.5, 0.17], "workspace_max_m": [0.6, -0.1, 0.45]},
        "force": {"approach_speed_mps": 0.01},
    },
    "maneuvers": [
        {"kind": "asterisk", "speeds": [0.05], "directions": [0], "stroke_length_m": 0.01,
         "accel_mps2": 1.0, "pause_before_s": 0.5, "pause_turn_s": 0.1, "pause_between_s": 0.2,
         "pause_after_s": 0.5},
    ],
}  # fmt: skip


@dataclass(frozen=True)
class Recorded:
    report: TrialReport
    world: list[WorldSample]
    dataset: Path


def _provider(rig: SimRig) -> Any:
    def open_arm() -> ConnectedArm:
        arm = UrArm(rig.robot_host)
        arm.connect()
        return arm

    @contextlib.contextmanager
    def provide(surface: SurfaceSpec) -> Iterator[RigEndpoints]:
        yield RigEndpoints(
            robot_url=rig.robot_url,
            takktile_url=rig.takktile_url,
            open_arm=open_arm,
            open_takktile=lambda: open_takktile(rig.takktile_url),
            open_robot=lambda: open_robot(rig.robot_url),
            **rig_ft300(rig),
        )

    return provide


@pytest.fixture(scope="module")
def recorded(sim_rig_pool: SimRigPool, tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    """The trial, the world's ground truth over it, and its dataset (every valid window kept)."""
    rig = sim_rig_pool.get(surface="planar")
    rig.faults.reset()  # arm home, the F/T sensor's zero reference dropped: its offset shows
    out = tmp_path_factory.mktemp("issue14")
    plan = parse_plan(PLAN | {"output": {"directory": str(out / "trials")}})
    with rig.feed() as feed:
        (report,) = CampaignRunner(plan, CampaignConfig(out_dir=out / "trials"), _provider(rig)).run()
        world = feed.history()
    assert report.status == "recorded", report.message
    # Windows of 0.5 s: on main the stretch in the air lasted 1.0-1.2 s, about one default window
    # (100 samples), so whether any of 100 samples ended in it depended on the machine's timing.
    config = ExportConfig(window=WindowConfig(length=50), balance=Balance.NONE, formats=(Format.PARQUET,))
    export_dataset([out / "trials"], out / "dataset", config)
    return Recorded(report, world, out / "dataset")


def _samples(dataset: Path) -> tuple[pl.DataFrame, npt.NDArray[np.int64]]:
    """The trial's exported samples and the rows its windows end on."""
    (windows,) = dataset.glob("windows/split=*/*.parquet")
    samples = pl.read_parquet(dataset / "samples" / windows.parent.name / windows.name)
    return samples, pl.read_parquet(windows).get_column("end_row").to_numpy().astype(np.int64)


def _in_air(world: list[WorldSample], stamp_ns: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
    """True where the world feed has the fingertip off the surface throughout ±AROUND_NS.

    The feed is ground truth sent over a socket: a test process the machine starves misses some
    of it, so a sample it has nothing on within ±AROUND_NS is not judged (False), and at least
    95 % of the samples must be covered."""
    t = np.array([w.stamp_ns for w in world], dtype=np.int64)
    touching = np.concatenate([[0], np.cumsum([w.in_contact for w in world])])
    lo = np.searchsorted(t, stamp_ns - AROUND_NS)
    hi = np.searchsorted(t, stamp_ns + AROUND_NS, side="right")
    covered = hi > lo
    assert covered.mean() >= 0.95, f"the world feed covers only {covered.mean():.1%} of the samples"
    out: npt.NDArray[np.bool_] = covered & (touching[hi] - touching[lo] == 0)
    return out


def test_no_exported_window_ends_on_a_sample_in_the_air(recorded: Recorded) -> None:
    samples, ends = _samples(recorded.dataset)
    stamps = samples.get_column("stamp_ns").to_numpy().astype(np.int64)
    air = _in_air(recorded.world, stamps)
    assert air.sum() > 20, "the trial should hold samples in the air (the approach at least)"
    assert len(ends) > 100
    in_air = ends[air[ends]]
    assert not len(in_air), (
        f"{len(in_air)} of {len(ends)} windows end on samples in the air (rows {in_air[:5].tolist()}…, "
        f"normal force {samples['normal_force_n'].to_numpy()[in_air[:5]].round(2).tolist()} N)"
    )
    labelled = samples.get_column("labelled").to_numpy()
    assert not (labelled & air).any(), "samples in the air are labelled"


def test_no_exported_window_ends_with_the_barometers_at_noise(recorded: Recorded) -> None:
    samples, ends = _samples(recorded.dataset)
    counts = np.abs(samples.select(f"pressure_zeroed_counts_{c}" for c in range(6)).to_numpy())
    assert (counts[ends].mean(axis=1) >= NOISE_COUNTS).all()


def test_the_force_is_zeroed_before_the_first_sample_and_the_record_says_when(recorded: Recorded) -> None:
    path = recorded.report.path
    assert path is not None
    with TrialReader(path) as reader:
        contact = reader.metadata.get("contact")
        sync = reader.frame("/sync/sample")
    assert contact is not None, "the trial has no contact record"
    assert json.loads(contact["rule"]) == "force_and_barometers" and json.loads(contact["force_zeroed"])
    zeroed_ns = json.loads(contact["zeroed_stamp_ns"])
    stamps = sync.get_column("stamp_ns").to_numpy().astype(np.int64)
    assert zeroed_ns <= stamps[0], "a sample precedes the force zeroing"
    assert _in_air(recorded.world, np.array([zeroed_ns]))[0], "zeroed in contact"
    # The offset the zeroing removed was the reset sensor's (~0.7 N along the normal); the first
    # samples, in the air, read the zeroed force: noise (0.05 N rms).
    assert abs(json.loads(contact["offset_normal_n"])) > 0.3
    first = np.abs(sync.head(20).get_column("tcp_force_2").to_numpy())
    assert _in_air(recorded.world, stamps[:20]).all() and first.max() < 0.3
    _, ends = _samples(recorded.dataset)
    assert (stamps[ends] >= zeroed_ns).all()
