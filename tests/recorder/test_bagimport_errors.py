"""What the importer refuses, with which message: mapping, unknown types, corrupt bags, overwrites."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from recorder.bagimport import (
    BagImportError,
    BagReadError,
    ImportOptions,
    MappingSyntaxError,
    MissingTopicError,
    NoVelocitySourceError,
    UnknownTypeError,
    import_bags,
    parse_map_options,
    resolve_streams,
)
from recorder.bagimport.columns import match_nearest
from recorder.bagimport.convert import split_segments, trial_name
from sim.bagbuilder import BagSpec, recording, write_ros1_bag, write_ros2_bag


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return write_ros1_bag(tmp_path / "ok.bag", recording(0.5))


def options(tmp_path: Path, **kwargs: object) -> ImportOptions:
    return ImportOptions(out_dir=tmp_path, **kwargs)  # type: ignore[arg-type]


# -- mapping -----------------------------------------------------------------------------------
def test_parse_map_options() -> None:
    assert parse_map_options(["velocity=/slip_velocity", "wrench=", "pose=tcp"]) == {
        "velocity": "/slip_velocity",
        "wrench": None,
        "pose": "/tcp",
    }
    with pytest.raises(MappingSyntaxError, match="expected STREAM=TOPIC"):
        parse_map_options(["velocity"])
    with pytest.raises(MappingSyntaxError, match="unknown stream 'speed'; streams are raw, pressure"):
        parse_map_options(["speed=/x"])
    with pytest.raises(MappingSyntaxError, match="twice"):
        parse_map_options(["pose=/a", "pose=/b"])


def test_resolve_streams_defaults_types_and_ambiguity() -> None:
    twist = "geometry_msgs/msg/TwistStamped"
    streams = resolve_streams(
        {"/takktile/calibrated": "takktile_ros/msg/Touch", "/ur_driver/tool_velocity": twist}
    )
    assert (streams.pressure, streams.velocity, streams.raw, streams.pose) == (
        "/takktile/calibrated",
        "/ur_driver/tool_velocity",
        None,
        None,
    )
    streams = resolve_streams({"/finger/raw": "takktile_ros/msg/Raw", "/my_twist": twist})
    assert (streams.raw, streams.velocity, streams.tactile) == ("/finger/raw", "/my_twist", "/finger/raw")
    with pytest.raises(MissingTopicError, match="several possible velocity topics"):
        resolve_streams({"/takktile/raw": "takktile_ros/msg/Raw", "/a": twist, "/b": twist})
    with pytest.raises(NoVelocitySourceError, match="--map velocity=TOPIC"):
        resolve_streams({"/takktile/raw": "takktile_ros/msg/Raw"})
    with pytest.raises(MissingTopicError, match="no tactile data"):
        resolve_streams({"/tool_velocity": twist})
    with pytest.raises(MissingTopicError, match="--map pose=/nope: the bag has no topic /nope"):
        resolve_streams({"/takktile/raw": "takktile_ros/msg/Raw", "/tool_velocity": twist}, {"pose": "/nope"})


def test_helpers() -> None:
    index, ok = match_nearest(np.array([10, 20, 30, 100]), np.array([11, 19, 21, 31]), 2)
    assert index.tolist() == [0, 1, 3, 3] and ok.tolist() == [True, True, True, False]
    assert split_segments(np.array([0, 1, 2, 10, 11, 30]), 5) == [(0, 3), (3, 5), (5, 6)]
    assert trial_name(Path("/x/takktile R 1611780280.bag")) == "takktile_R_1611780280"


# -- bags the importer refuses ---------------------------------------------------------------
def test_no_velocity_source(tmp_path: Path) -> None:
    bag = write_ros1_bag(tmp_path / "novel.bag", recording(0.5), BagSpec(velocity_topic=None))
    with pytest.raises(NoVelocitySourceError, match=r"novel\.bag has no velocity source"):
        import_bags([bag], options(tmp_path))
    assert not list(tmp_path.glob("*.mcap"))


def test_missing_mapped_topic(tmp_path: Path, bag: Path) -> None:
    with pytest.raises(
        MissingTopicError, match=r"--map velocity=/slip_velocity: .* has no topic /slip_velocity"
    ):
        import_bags([bag], options(tmp_path, overrides={"velocity": "/slip_velocity"}))


def test_unknown_velocity_type(tmp_path: Path) -> None:
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("float64 speed\n", "foo_msgs/msg/Speed"))
    rec = recording(0.3)
    path = write_ros1_bag(tmp_path / "base.bag", rec, BagSpec(velocity_topic=None))
    custom = tmp_path / "custom.bag"
    with Writer1(custom) as writer:
        conn = writer.add_connection("/tool_velocity", "foo_msgs/msg/Speed", typestore=store)
        writer.write(
            conn,
            int(rec.tactile_ns[0]),
            store.serialize_ros1(store.types["foo_msgs/msg/Speed"](speed=1.0), "foo_msgs/msg/Speed"),
        )
    with pytest.raises(
        UnknownTypeError, match=r"/tool_velocity \(foo_msgs/msg/Speed\) has no velocity fields"
    ):
        import_bags([path, custom], options(tmp_path, join=True))


def test_ros2_bag_without_definitions(tmp_path: Path) -> None:
    rec = recording(0.3)
    path = tmp_path / "nodefs"
    with Writer2(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        raw = writer.add_connection(
            "/takktile/raw", "takktile_ros/msg/Raw", msgdef="", rihs01="RIHS01_" + "0" * 64
        )
        writer.write(raw, int(rec.tactile_ns[0]), b"\x00\x01\x00\x00" + bytes(8))
        store = get_typestore(Stores.ROS2_HUMBLE)
        twist = writer.add_connection("/tool_velocity", "geometry_msgs/msg/Twist", typestore=store)
        vector = store.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        msg = store.types["geometry_msgs/msg/Twist"](linear=vector, angular=vector)
        writer.write(twist, int(rec.tactile_ns[0]), store.serialize_cdr(msg, "geometry_msgs/msg/Twist"))
    with pytest.raises(
        UnknownTypeError, match=r"takktile_ros/msg/Raw .* cannot be decoded: the bag holds no definition"
    ):
        import_bags([path], options(tmp_path))


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (b"", "empty file"),
        (b"hello world, not a bag\n", "not a ROS bag"),
        (b"#ROSBAG V2.0\n" + b"\x00" * 20, "not a readable bag"),
    ],
)
def test_corrupt_files(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "bad.bag"
    path.write_bytes(content)
    with pytest.raises(BagReadError, match=match):
        import_bags([path], options(tmp_path))


def test_truncated_bags(tmp_path: Path, bag: Path) -> None:
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])
    with pytest.raises(BagReadError, match=r"cut\.bag: not a readable bag"):
        import_bags([cut], options(tmp_path))
    r2 = write_ros2_bag(tmp_path / "r2", recording(0.5), storage="mcap")
    storage = r2 / "r2.mcap"
    storage.write_bytes(storage.read_bytes()[:-100])
    with pytest.raises(BagReadError, match="r2: not a readable bag"):
        import_bags([r2], options(tmp_path))


def test_refuses_to_overwrite_and_to_collide(tmp_path: Path, bag: Path) -> None:
    import_bags([bag], options(tmp_path))
    with pytest.raises(BagImportError, match=r"ok\.mcap already exists; refusing to overwrite"):
        import_bags([bag], options(tmp_path))
    other = tmp_path / "sub"
    other.mkdir()
    twin = write_ros1_bag(other / "ok.bag", recording(0.3))
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(BagImportError, match="would both become trial ok"):
        import_bags([bag, twin], options(out))
    assert not list(out.iterdir())


def test_invalid_options(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="--surface cylinder needs --surface-axis"):
        ImportOptions(out_dir=tmp_path, surface="cylinder")
    with pytest.raises(ValueError, match="--gap-s must be > 0"):
        ImportOptions(out_dir=tmp_path, gap_s=0)
    with pytest.raises(BagImportError, match=r"output directory .* does not exist"):
        import_bags([tmp_path / "x.bag"], ImportOptions(out_dir=tmp_path / "missing"))
