"""Valid trials to damage.

* ``synthetic``: `sim.synthetic`'s trial, zstd chunks, as the recorder writes them;
* ``plain``: every slipkit topic, uncompressed, so a flipped byte lands in a CDR payload itself
  (not in a compressed stream that then fails as a whole), with a /sync/sample stream that has
  contact and slip, so labelling and exporting have windows to work on.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from schemas import topics
from schemas.metadata import Calibration, RigInfo, SoftwareInfo, TrialInfo
from schemas.types import message_class
from schemas.writer import TrialWriter, WriterConfig
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.schemas.conftest import sample_messages

SAMPLES = 250  # 2.5 s at 100 Hz: 151 windows of 100 samples; several flushes and chunks
FRAME_ID = "fingertip"


def sync_sample(writer: TrialWriter, i: int) -> Any:
    """Sample `i` of a fingertip pressed at 5 N, static, then sliding along x at 5 cm/s."""
    stamp = i * 10_000_000
    speed = np.zeros(6)
    speed[0] = 0.05 if i >= SAMPLES // 2 else 0.0
    pose = np.array([0.4 + 0.05 * max(0, i - SAMPLES // 2) * 0.01, -0.3, 0.199, math.pi, 0.0, 0.0])
    counts = np.full(6, -300.0) + np.sin(i * 0.7) * 40.0 * (speed[0] > 0)
    return message_class("slipkit_msgs/msg/SyncSample")(
        header=writer.header(stamp, FRAME_ID),
        seq=i,
        takktile_seq=i,
        robot_seq=i,
        stamp_ns=stamp,
        sync_mode=0,
        robot_valid=True,
        robot_age_ns=2_000_000,
        robot_skew_ns=0,
        pressure_kpa=101.3 - counts * 0.126,
        pressure_zeroed_kpa=-counts * 0.126,
        pressure_zeroed_counts=counts,
        temperature_c=np.full(6, 25.0),
        tcp_pose=pose,
        tcp_speed=speed,
        tcp_force=np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]),
    )


def write_plain_trial(path: Path, *, only_sync: bool = False) -> Path:
    """A finished, uncompressed trial in small chunks, flushed every 0.5 s of its virtual clock."""
    clock = [0]
    with TrialWriter(
        path,
        trial=TrialInfo(trial_id=path.name.removesuffix(".mcap"), maneuver="translation", source="simulated"),
        rig=RigInfo(alive_map=(63, 0, 0, 0, 0, 0, 0, 0), takktile_url="synthetic", robot_url="synthetic"),
        calibration=Calibration(),
        software=SoftwareInfo(slipkit_version="faults"),
        config=WriterConfig(compression="none", chunk_size=16 * 1024),
        monotonic_ns=lambda: clock[0],
        wall_ns=lambda: 1_700_000_000_000_000_000,
    ) as writer:
        for i in range(SAMPLES):
            clock[0] = i * 10_000_000
            messages = {} if only_sync else sample_messages(writer, i)
            messages[topics.SYNC_SAMPLE] = sync_sample(writer, i)
            for topic, message in messages.items():
                writer.write(topic, message, clock[0])
    return path


class Trials(dict[str, bytes]):
    """Trial bytes by name, shown by size (hypothesis prints the arguments of a failing example)."""

    def __repr__(self) -> str:
        return "Trials(" + ", ".join(f"{k}: {len(v)} bytes" for k, v in self.items()) + ")"


@pytest.fixture(scope="session")
def base_trials(tmp_path_factory: pytest.TempPathFactory) -> Trials:
    """The bytes of the valid trials the malformed inputs are made from, by name."""
    folder = tmp_path_factory.mktemp("base")
    synthetic = write_synthetic_trial(
        folder / "synthetic.mcap", SyntheticTrial(duration_s=1.5, raw_streams=True)
    )
    plain = write_plain_trial(folder / "plain.mcap")
    return Trials(synthetic=synthetic.read_bytes(), plain=plain.read_bytes())


@pytest.fixture(scope="session")
def sync_only_trial(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    """An uncompressed trial with only /sync/sample: every frame id in it belongs to a SyncSample."""
    return write_plain_trial(tmp_path_factory.mktemp("sync") / "sync.mcap", only_sync=True).read_bytes()
