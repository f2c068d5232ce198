"""The world model's invariants: contact mechanics, friction, pressure field, determinism."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim.world import SURFACES, World, WorldConfig
from sim.world_rotations import integrate_rotation, rotvec_to_matrix
from sim.world_taxels import taxel_positions

HOME_ROT = rotvec_to_matrix(np.array([math.pi, 0.0, 0.0]))
APEX = np.array([0.40, -0.30, 0.200])
DT = 0.002
ZERO = np.zeros(3)
#: MPL115A2: about 0.126 kPa per Padc count, Padc falls as pressure rises (docs/hardware.md §2).
KPA_PER_COUNT = 0.126


def press(world: World, depth_m: float, *, offset_xy: tuple[float, float] = (0.0, 0.0),
          rot: np.ndarray = HOME_ROT, steps: int = 100) -> np.ndarray:  # fmt: skip
    position = APEX + np.array([offset_xy[0], offset_xy[1], -depth_m])
    wrench = np.zeros(6)
    for _ in range(steps):
        wrench = world.step(position, rot, ZERO, ZERO, DT)
    return wrench


def contact_increase(world: World) -> np.ndarray:
    """Pressure above the no-contact baseline of this world (kPa)."""
    return np.array(world.state.pressure_kpa) - world.config.atmosphere_kpa - world.preload_kpa


def slide(
    world: World, speed_m_s: float, seconds: float, depth_m: float = 0.0013
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Press, then move along +x; returns per-step (fx, normal, slipping, pressures)."""
    press(world, depth_m)
    position = APEX + np.array([0.0, 0.0, -depth_m])
    velocity = np.array([speed_m_s, 0.0, 0.0])
    rows = []
    for _ in range(round(seconds / DT)):
        position = position + velocity * DT
        wrench = world.step(position, HOME_ROT, velocity, ZERO, DT)
        s = world.state
        rows.append((wrench[0], s.normal_force_n, s.slipping_translational, s.pressure_kpa))
    fx = np.array([r[0] for r in rows])
    normal = np.array([r[1] for r in rows])
    slipping = np.array([r[2] for r in rows])
    pressures = np.array([r[3] for r in rows])
    return fx, normal, slipping, pressures


def test_free_space_has_no_contact() -> None:
    world = World()
    wrench = world.step(np.array([0.40, -0.30, 0.25]), HOME_ROT, ZERO, ZERO, DT)
    state = world.state
    assert not state.in_contact
    assert state.normal_force_n == 0.0
    assert np.allclose(wrench, 0.0)
    assert np.allclose(state.pressure_kpa, world.config.atmosphere_kpa + world.preload_kpa,
                       atol=0.2)  # fmt: skip


@pytest.mark.parametrize("surface", SURFACES)
def test_force_grows_with_indentation_and_points_up(surface: str) -> None:
    forces = []
    for depth in (0.0005, 0.001, 0.0015, 0.002, 0.0025):
        world = World(WorldConfig(surface=surface))
        wrench = press(world, depth)
        forces.append(world.state.normal_force_n)
        assert wrench[2] == pytest.approx(world.state.normal_force_n, rel=1e-6)  # +Fz pressing
    assert all(b > a for a, b in itertools.pairwise(forces))
    assert 1.0 < forces[0] < 3.0 and 8.0 < forces[3] < 14.0  # 0.5-2.5 mm spans ~2.5-10 N


def test_ten_newtons_gives_about_minus_five_hundred_counts() -> None:
    world = World()
    depth = 0.0015
    while world.state.normal_force_n < 10.0:
        depth += 0.0001
        press(world, depth, steps=20)
    counts = -contact_increase(world) / KPA_PER_COUNT
    assert -650 < counts.min() < -350
    assert counts.max() < 0  # every taxel sees the load


@pytest.mark.parametrize("axis", [0, 1])
def test_pressure_centroid_follows_contact_point(axis: int) -> None:
    positions = taxel_positions(0.006, 0.006)
    centroids, contacts = [], []
    for offset in (-0.004, -0.002, 0.0, 0.002, 0.004):
        world = World(WorldConfig(surface="sphere"))
        xy = (offset, 0.0) if axis == 0 else (0.0, offset)
        press(world, 0.0015, offset_xy=xy)
        increase = contact_increase(world)
        centroids.append(float(increase @ positions[:, axis] / increase.sum()))
        point = np.array(world.state.contact_point)
        tcp = np.array(world.state.tcp_pose[:3])
        contacts.append(float(((point - tcp) @ HOME_ROT)[axis]))  # sensor frame
    assert all(b > a for a, b in itertools.pairwise(contacts)) or all(
        b < a for a, b in itertools.pairwise(contacts)
    )
    assert np.corrcoef(centroids, contacts)[0, 1] > 0.99


def test_static_friction_holds_until_the_limit_then_slips() -> None:
    world = World()
    fx, normal, slipping, _ = slide(world, 0.005, 0.6)
    onset = int(np.argmax(slipping))
    assert onset > 0 and slipping[onset:].mean() > 0.95
    mu = world.config.friction
    stuck_ratio = np.abs(fx[:onset]) / normal[:onset]
    assert stuck_ratio.max() == pytest.approx(mu.mu_static, rel=0.1)
    kinetic_ratio = np.abs(fx[-100:]).mean() / normal[-100:].mean()
    assert kinetic_ratio == pytest.approx(mu.mu_kinetic, rel=0.1)
    assert (fx[:onset] <= 0).all()  # friction opposes the motion (+x)


def test_slip_onset_shows_a_transient_and_shear_shifts_the_pressure() -> None:
    world = World()
    fx, _normal, slipping, pressures = slide(world, 0.05, 0.3)
    onset = int(np.argmax(slipping))
    assert np.abs(fx[onset : onset + 10]).max() > 1.2 * np.abs(fx[-50:]).mean()
    # Dragged toward +x, the rubber shears back: the -x column (channels 0, 5) gains pressure.
    left = pressures[-50:, [0, 5]].mean() - pressures[:1, [0, 5]].mean()
    right = pressures[-50:, [2, 3]].mean() - pressures[:1, [2, 3]].mean()
    assert left > 1.0 > -1.0 > right


def test_micro_vibration_grows_with_speed() -> None:
    amplitudes = []
    for speed in (0.025, 0.05, 0.1):
        _fx, normal, _slipping, pressures = slide(World(), speed, 0.8)
        tail = pressures[200:]
        amplitudes.append(float(np.diff(tail, axis=0).std()))
        assert normal[200:].std() > 0  # the normal force vibrates too
    assert amplitudes[0] < amplitudes[1] < amplitudes[2]


def test_no_vibration_while_sticking() -> None:
    world = World(WorldConfig(pressure_noise_kpa=0.0))
    press(world, 0.0013)
    before = np.array(world.state.pressure_kpa)
    press(world, 0.0013, steps=50)
    assert np.abs(np.array(world.state.pressure_kpa) - before).max() < 0.05  # only drift


def test_rotation_about_the_normal_slips_and_twists_the_distribution() -> None:
    world = World(WorldConfig(pressure_noise_kpa=0.0))
    press(world, 0.0015)
    before = contact_increase(world)
    rot, spin = HOME_ROT, np.array([0.0, 0.0, 1.0])
    position = APEX - np.array([0.0, 0.0, 0.0015])
    rotational = []
    for _ in range(300):
        rot = integrate_rotation(rot, spin, DT)
        world.step(position, rot, ZERO, spin, DT)
        rotational.append(world.state.slipping_rotational)
        assert not world.state.slipping_translational
    assert not rotational[0] and rotational[-1]
    change = contact_increase(world) - before
    # A twist is point-symmetric: opposite corners move together, adjacent ones oppositely.
    assert np.sign(change[0]) == np.sign(change[3]) != np.sign(change[2]) == np.sign(change[5])


def test_same_seed_same_world_other_seed_other_noise() -> None:
    def run(seed: int) -> list[tuple[float, ...]]:
        world = World(WorldConfig(seed=seed))
        slide(world, 0.05, 0.2)
        return [world.state.pressure_kpa, world.state.contact_wrench]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_temperature_drifts_slowly() -> None:
    world = World()
    temperatures = []
    for _ in range(60):
        for _ in range(500):
            world.step(np.array([0.4, -0.3, 0.25]), HOME_ROT, ZERO, ZERO, DT)
        temperatures.append(world.state.temperature_c)
    steps = np.abs(np.diff(temperatures))
    assert 0 < steps.max() < 0.2  # per simulated second
    assert abs(temperatures[-1] - world.config.reference_temperature_c) < 2.0


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="not one of"):
        WorldConfig(surface="cone")
    with pytest.raises(ValueError, match="must be positive"):
        WorldConfig(dome_radius_m=0.0)


def test_channel_layout_top_row_is_sensor_plus_y() -> None:
    # Over the sphere, a TCP offset toward base +y puts the contact at sensor +y (base -y).
    world = World(WorldConfig(surface="sphere"))
    press(world, 0.0015, offset_xy=(0.0, 0.003))
    increase = contact_increase(world)
    assert increase[[5, 4, 3]].sum() > increase[[0, 1, 2]].sum()
    world = World(WorldConfig(surface="sphere"))
    press(world, 0.0015, offset_xy=(-0.003, 0.0))  # contact at sensor +x: right column
    increase = contact_increase(world)
    assert increase[[2, 3]].sum() > increase[[0, 5]].sum()
