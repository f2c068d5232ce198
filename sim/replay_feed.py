"""The replay rig's source of world state: a recorded trial played on the rig's clock.

`ReplayFeed` stands where the world model stands in a live rig (sim/rig.py). Time is re-based:
the trial's first sample (`RecordedTrial.t0_ns`) maps to the replay's first controller cycle,
and each recorded sample keeps its offset from it. With `loop`, the trial starts again one frame
period after its last sample; without, the rig holds the last state once the trial is over.

* **Arm** (`robot`): the controller serves its own cycle rate (125 Hz CB3, 500 Hz e-Series),
  whatever rate the trial was recorded at, so between recorded samples the state is
  *interpolated*: position, speed and force linearly, orientation along the shorter arc
  (slerp), in the bracketing samples' rotation-vector form. Each recorded sample comes back
  exactly at its own instant, and a client sampling at another rate sees the arm move as smoothly
  as it did; holding the last sample instead would lag the pose by up to one recorded period and
  make it a staircase that the twist contradicts. Before the first and after the last sample the
  nearest one is held.
* **Barometers** (`due_frames`): counts are what the chips converted, so they are never
  interpolated: each recorded frame is sent as it is, stamped with its re-based sample time, a
  little (`lead_ns`) before that time; the emulated board (sim/takktile_board.py) converts, at
  each of its own frame times, the newest frame whose time has come. The board's frame rate is
  what the client starts it at; at the recorded rate each recorded frame is served once, apart
  from the odd one repeated or skipped where the two clocks' phases cross.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np

from schemas.rotations import interpolate_rotvec
from sim.replay_packets import ReplayBoard, ReplayFrame, encode_calibration, encode_frame
from sim.replay_trial import RecordedTrial
from sim.takktile_chips import alive_sensors, compensated
from sim.takktile_sources import RecordedCounts
from sim.world_state import TAXEL_COUNT, WorldState

LEAD_NS: Final = 50_000_000
_NO_CONTACT_POINT = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ArmState:
    """The arm at one instant, as RTDE reports it."""

    tcp_pose: tuple[float, ...]
    tcp_speed: tuple[float, ...]
    tcp_force: tuple[float, ...]


class ReplayFeed:
    """One recorded trial on the rig's monotonic clock (ns); `start` sets its origin."""

    def __init__(self, trial: RecordedTrial, *, loop: bool = False, lead_ns: int = LEAD_NS) -> None:
        self.trial = trial
        self.loop = loop
        self.lead_ns = lead_ns
        self.board = ReplayBoard(
            alive_map=trial.alive_map, coefficient_bytes=trial.coefficient_bytes, serial=trial.serial
        )
        self.pass_ns = trial.duration_ns + trial.frame_period_ns  # one pass, then the next starts
        self.start_ns: int | None = None
        self._next = (0, 0)  # (loop, frame index) of the next frame to send
        self._last_sent: ReplayFrame | None = None
        self._offsets = trial.frame_ns - trial.t0_ns
        self._frame_offsets = self._offsets.tolist()
        unit = [i for i, (r, _c) in enumerate(alive_sensors(trial.alive_map)) if r == trial.unit]
        chips = b"".join(trial.coefficient_bytes[8 * i : 8 * i + 8] for i in unit)
        # The unit row's kPa and °C of every frame, for the world packet (computed once).
        self._unit_kpa, self._unit_celsius = compensated(trial.padc[:, unit], trial.tadc[:, unit], chips)

    def start(self, now_ns: int) -> None:
        self.start_ns = now_ns

    @property
    def started(self) -> bool:
        return self.start_ns is not None

    def _elapsed(self, now_ns: int) -> int:
        assert self.start_ns is not None, "ReplayFeed.start() first"
        return max(0, now_ns - self.start_ns)

    def finished(self, now_ns: int) -> bool:
        """Whether a replay without `loop` has passed its last sample (it holds it from then)."""
        return not self.loop and self.started and self._elapsed(now_ns) > self.trial.duration_ns

    def position(self, now_ns: int) -> tuple[int, int]:
        """(pass, offset from the trial's t0 in ns) of `now_ns`; past the end, the end."""
        elapsed = self._elapsed(now_ns)
        if self.loop:
            return elapsed // self.pass_ns, min(elapsed % self.pass_ns, self.trial.duration_ns)
        return 0, min(elapsed, self.trial.duration_ns)

    # -- the arm --------------------------------------------------------------------------

    def robot(self, now_ns: int) -> ArmState:
        """The arm's state at `now_ns`: interpolated between the bracketing recorded samples."""
        trial = self.trial
        t = trial.t0_ns + self.position(now_ns)[1]
        ns = trial.robot_ns
        i = int(np.searchsorted(ns, t, side="right")) - 1
        if i < 0:
            return self._sample(0)
        if i >= len(ns) - 1:
            return self._sample(len(ns) - 1)
        u = (t - int(ns[i])) / (int(ns[i + 1]) - int(ns[i]))
        p0, p1 = trial.tcp_pose[i], trial.tcp_pose[i + 1]
        rotation = interpolate_rotvec(p0[3:].tolist(), p1[3:].tolist(), u)
        position = p0[:3] + u * (p1[:3] - p0[:3])
        speed = trial.tcp_speed[i] + u * (trial.tcp_speed[i + 1] - trial.tcp_speed[i])
        force = trial.tcp_force[i] + u * (trial.tcp_force[i + 1] - trial.tcp_force[i])
        return ArmState(
            tcp_pose=(*position.tolist(), *rotation),
            tcp_speed=tuple(speed.tolist()),
            tcp_force=tuple(force.tolist()),
        )

    def _sample(self, i: int) -> ArmState:
        t = self.trial
        return ArmState(
            tcp_pose=tuple(t.tcp_pose[i].tolist()),
            tcp_speed=tuple(t.tcp_speed[i].tolist()),
            tcp_force=tuple(t.tcp_force[i].tolist()),
        )

    # -- the barometers -------------------------------------------------------------------

    def frame_stamp_ns(self, loop: int, index: int) -> int:
        """When frame `index` of pass `loop` is served: its re-based sample time."""
        assert self.start_ns is not None, "ReplayFeed.start() first"
        return self.start_ns + loop * self.pass_ns + int(self._frame_offsets[index])

    def due_frames(self, now_ns: int) -> list[ReplayFrame]:
        """The frames to send now (stamped up to `lead_ns` ahead), each once, in order."""
        out: list[ReplayFrame] = []
        loop, index = self._next
        count = len(self._frame_offsets)
        while True:
            if index >= count:
                if not self.loop:
                    break
                loop, index = loop + 1, 0
            stamp = self.frame_stamp_ns(loop, index)
            if stamp > now_ns + self.lead_ns:
                break
            out.append(self._frame(loop, index, stamp))
            index += 1
        self._next = (loop, index)
        if out:
            self._last_sent = out[-1]
        return out

    def _frame(self, loop: int, index: int, stamp: int) -> ReplayFrame:
        t = self.trial
        counts = RecordedCounts(stamp, tuple(t.padc[index].tolist()), tuple(t.tadc[index].tolist()))
        return ReplayFrame(index=index, loop=loop, counts=counts)

    def greeting(self) -> bytes:
        """What a new feed consumer gets first: the board, and the frame sent last (the current
        one, or the next due), so it never has a board without counts."""
        frame = self._last_sent
        if frame is None:
            frame = self._frame(0, 0, self.frame_stamp_ns(0, 0) if self.started else 0)
        return encode_calibration(self.board) + encode_frame(frame)

    # -- the feed's world packet ----------------------------------------------------------

    def world_state(self, now_ns: int, arm: ArmState) -> WorldState:
        """What the feed's world packet carries in a replay: the recorded arm, and the unit row's
        pressures compensated from the current frame (contact and slip are not recorded: false)."""
        offset = self.position(now_ns)[1]
        index = max(0, int(np.searchsorted(self._offsets, offset, side="right")) - 1)
        kpa, celsius = self._unit_kpa[index], self._unit_celsius[index]
        force = arm.tcp_force
        return WorldState(
            time_s=offset / 1e9,
            pressure_kpa=tuple(kpa.tolist()) if len(kpa) == TAXEL_COUNT else (math.nan,) * TAXEL_COUNT,
            temperature_c=float(np.mean(celsius)) if len(celsius) else math.nan,
            tcp_pose=arm.tcp_pose,
            tcp_twist=arm.tcp_speed,
            contact_wrench=force,
            normal_force_n=float(force[2]),
            contact_point=_NO_CONTACT_POINT,
            in_contact=False,
            slipping_translational=False,
            slipping_rotational=False,
        )

    def status(self, now_ns: int) -> dict[str, object]:
        """For the rig's status: where the replay is."""
        if not self.started:
            return {"trial": str(self.trial.path), "started": False}
        loop, offset = self.position(now_ns)
        return {
            "trial": str(self.trial.path),
            "started": True,
            "loop": self.loop,
            "pass": loop,
            "position_s": offset / 1e9,
            "duration_s": self.trial.duration_ns / 1e9,
            "finished": self.finished(now_ns),
        }
