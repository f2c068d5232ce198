"""Trial → rosbag2 (MCAP storage) → rosbags' AnyReader, and back through the importer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from ruamel.yaml import YAML

from recorder.bagimport import ImportOptions, import_bags
from schemas import topics
from schemas.bagexport import export_trial
from schemas.errors import ExportError
from schemas.trial import TrialReader
from schemas.types import deserialize
from sim.bagbuilder import BagSpec, recording, write_ros1_bag


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("export")
    bag = write_ros1_bag(
        root / "legacy.bag", recording(1.0), BagSpec(variant="header", wrench_topic="/wrench")
    )
    (imported,) = import_bags([bag], ImportOptions(out_dir=root))
    return imported.path


def test_export_is_a_rosbag2_directory_rosbags_reads(tmp_path: Path, trial: Path) -> None:
    result = export_trial(trial, tmp_path)
    assert result.bag == tmp_path / "legacy"
    assert sorted(p.name for p in result.bag.iterdir()) == ["legacy.mcap", "metadata.yaml"]
    info = YAML(typ="safe").load((result.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "mcap"
    record = json.loads(info["custom_data"]["slipkit.trial"])  # the MCAP metadata map: JSON per field
    assert json.loads(record["source"]) == "imported"

    with TrialReader(trial) as reader:
        expected = {
            t: [(lt, bytes(d)) for lt, cid, d in reader.iter_raw() if cid == c.channel_id]
            for t, c in reader.channels.items()
        }
        types = {t: c.typename for t, c in reader.channels.items()}
    got: dict[str, list[tuple[int, bytes]]] = {}
    with AnyReader([result.bag]) as reader:  # checks every RIHS01 hash against the definitions
        assert {c.topic: c.msgtype for c in reader.connections} == {
            t: types[t] for t in expected if expected[t]
        }
        for connection, timestamp, data in reader.messages():
            got.setdefault(connection.topic, []).append((timestamp, bytes(data)))
            message = reader.deserialize(data, connection.msgtype)
            assert type(message).__name__.replace("__", "/") == connection.msgtype
    for topic, messages in expected.items():
        assert sorted(got.get(topic, [])) == sorted(messages), topic
    assert result.messages == sum(len(m) for m in expected.values())

    # the slipkit definitions in the bag decode exactly what our own typestore does
    with AnyReader([result.bag]) as reader:
        sync = [c for c in reader.connections if c.topic == topics.SYNC_SAMPLE]
        _, _, data = next(reader.messages(connections=sync))
        theirs = reader.deserialize(data, "slipkit_msgs/msg/SyncSample")
    ours = deserialize(data, "slipkit_msgs/msg/SyncSample")
    np.testing.assert_array_equal(theirs.tcp_speed, ours.tcp_speed)  # type: ignore[attr-defined]
    assert theirs.stamp_ns == ours.stamp_ns  # type: ignore[attr-defined]


def test_export_refuses_to_overwrite_or_a_missing_directory(tmp_path: Path, trial: Path) -> None:
    export_trial(trial, tmp_path)
    with pytest.raises(ExportError, match="already exists; refusing to overwrite"):
        export_trial(trial, tmp_path)
    with pytest.raises(ExportError, match=r"output directory .* does not exist"):
        export_trial(trial, tmp_path / "nowhere")
