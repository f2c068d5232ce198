"""The shared vocabulary agrees with the message definitions it mirrors."""

from __future__ import annotations

from schemas.topics import TOPIC_TYPES
from schemas.types import message_class, slipkit_typenames
from schemas.vocabulary import (
    STANDARD_RADIUS_M,
    SURFACE_KINDS,
    SURFACES,
    Phase,
    msg_phase_constants,
    phase_names,
    standard_radius_m,
)


def test_phases_are_the_maneuver_state_constants() -> None:
    # Adding, renaming or renumbering a PHASE_ constant in ManeuverState.msg fails here until the
    # enum follows.
    assert msg_phase_constants() == {p.name: int(p) for p in Phase}


def test_the_typestore_reads_the_same_phase_constants() -> None:
    cls = message_class("slipkit_msgs/msg/ManeuverState")
    from_store = {n.removeprefix("PHASE_"): int(getattr(cls, n)) for n in dir(cls) if n.startswith("PHASE_")}
    assert from_store == msg_phase_constants()


def test_phase_names_are_lower_case_labels() -> None:
    assert phase_names()[4] == "slide" and phase_names()[int(Phase.ABORT)] == "abort"
    assert len(phase_names()) == len(Phase)


def test_standard_radii_cover_every_curved_surface_name() -> None:
    curved = [s for s in (*SURFACES, *SURFACE_KINDS) if s != "planar"]
    assert sorted(set(curved)) == sorted(STANDARD_RADIUS_M)
    assert standard_radius_m("sphere") == 0.0381  # 1.5 in
    assert standard_radius_m("cylinder-y") == standard_radius_m("cylinder") == 0.0508  # 2 in
    assert standard_radius_m("planar") is None


def test_every_topic_type_is_a_registered_message() -> None:
    own = set(slipkit_typenames())
    for typename in TOPIC_TYPES.values():
        assert typename in own or typename.startswith("diagnostic_msgs/"), typename
