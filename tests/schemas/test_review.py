"""`schemas.review.mark_trial`: the `review` record, written by an atomic rewrite that keeps every
other record — checked with the mcap library's own reader and mcap-ros2-support's decoder."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory

from schemas.errors import MetadataError, TrialError, TrialFormatError
from schemas.metadata import TrialInfo
from schemas.reader import TrialReader
from schemas.review import mark_trial
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.cli import ROOT

Snapshot = dict[str, Any]


def snapshot(path: Path) -> Snapshot:
    """Everything an independent reader sees in a file, but its review."""
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        return {
            "header": reader.get_header(),
            "schemas": sorted((s.name, s.encoding, s.data) for s in summary.schemas.values()),
            "channels": sorted(
                (c.topic, c.message_encoding, sorted(c.metadata.items())) for c in summary.channels.values()
            ),
            "messages": [
                (c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _, c, m in reader.iter_messages(log_time_order=False)
            ],
            "attachments": [
                (a.name, a.media_type, a.log_time, a.create_time, a.data) for a in reader.iter_attachments()
            ],
            "metadata": [(m.name, m.metadata) for m in reader.iter_metadata() if m.name != "review"],
            "reviews": [m.metadata for m in reader.iter_metadata() if m.name == "review"],
            "compression": {i.compression for i in summary.chunk_indexes},
        }


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def trial(tmp_path: Path) -> Path:
    return write_synthetic_trial(tmp_path / "t.mcap", SyntheticTrial(duration_s=2.0, raw_streams=True))


def test_marking_keeps_every_message_and_record_and_reads_back(trial: Path) -> None:
    before = snapshot(trial)
    review = mark_trial(trial, "bad", "slid off the edge")
    after = snapshot(trial)
    assert {k: v for k, v in after.items() if k != "reviews"} == {
        k: v for k, v in before.items() if k != "reviews"
    }
    assert len(before["messages"]) > 500 and before["compression"] == {"zstd"}
    (stored,) = after["reviews"]
    assert {k: json.loads(v) for k, v in stored.items()} == {
        "verdict": "bad",
        "note": "slid off the edge",
        "marked_at": review.marked_at,
        "marked_by": review.marked_by,
    }
    assert review.marked_at.endswith("+00:00") and "." not in review.marked_at  # UTC, in seconds
    with TrialReader(trial) as reader:  # our reader: typed, and the streams still decode
        assert reader.review == review
        assert reader.frame("/sync/sample").height == 200
    with trial.open("rb") as f:  # mcap-ros2-support decodes every message by the embedded schemas
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == len(before["messages"])
    assert [p.name for p in trial.parent.iterdir()] == ["t.mcap"]  # no temporary copy left


def test_a_second_mark_replaces_the_first_review(trial: Path) -> None:
    mark_trial(trial, "bad", "first")
    mark_trial(trial, "good")
    (stored,) = snapshot(trial)["reviews"]
    assert json.loads(stored["verdict"]) == "good" and json.loads(stored["note"]) == ""


def test_attachments_channel_metadata_publish_times_and_lz4_chunks_are_kept(tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"
    with path.open("wb") as f:
        writer: Any = Writer(f, compression=CompressionType.LZ4)
        writer.start(profile="ros2", library="another writer")
        schema = writer.register_schema("std_msgs/msg/String", "ros2msg", b"string data")
        channel = writer.register_channel("/chatter", "cdr", schema, {"qos": "reliable"})
        for i in range(50):
            data = b"\x00\x01\x00\x00" + (4 + len(str(i))).to_bytes(4, "little") + f"n={i}".encode() + b"\x00"
            writer.add_message(channel, 1_000 + i, data, publish_time=900 + 2 * i, sequence=10 * i)
        writer.add_attachment(
            create_time=5, log_time=6, name="notes.txt", media_type="text/plain", data=b"hi"
        )
        writer.add_metadata("trial", TrialInfo(trial_id="foreign").to_record())
        writer.add_metadata("review", {"verdict": json.dumps("good")})  # an earlier review: replaced
        writer.finish()
    before = snapshot(path)
    mark_trial(path, "bad")
    after = snapshot(path)
    assert after["compression"] == {"lz4"}
    assert after["attachments"] == before["attachments"] == [("notes.txt", "text/plain", 6, 5, b"hi")]
    assert after["channels"] == [("/chatter", "cdr", [("qos", "reliable")])]
    assert after["messages"] == before["messages"] and after["messages"][3][2:4] == (906, 30)
    assert after["metadata"] == before["metadata"] and after["header"].library == "another writer"
    assert [json.loads(r["verdict"]) for r in after["reviews"]] == ["bad"]


def test_unfinished_unreadable_and_missing_files_are_refused_untouched(trial: Path, tmp_path: Path) -> None:
    partial = tmp_path / "p.mcap.partial"
    partial.write_bytes(trial.read_bytes()[:6000])
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file")
    cut = tmp_path / "cut.mcap"  # no .partial name, but no summary either
    cut.write_bytes(trial.read_bytes()[:6000])
    cases = [
        (partial, TrialError, "is an unfinished recording; recover it first"),
        (junk, TrialFormatError, "not an MCAP file"),
        (cut, TrialError, "is not a finished trial file"),
        (tmp_path / "missing.mcap", TrialError, "no such file"),
    ]
    for path, error, message in cases:
        before = digest(path) if path.exists() else None
        with pytest.raises(error, match=message):
            mark_trial(path, "bad")
        assert (digest(path) if path.exists() else None) == before
    with pytest.raises(MetadataError, match=r"review\.verdict must be one of good, bad"):
        mark_trial(trial, "meh")
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".marking")]


#: `slipkit mark` under a file-size limit: writes past it fail as a full disk would (EFBIG for ENOSPC).
FULL_DISK = textwrap.dedent(
    """
    import resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (16384, 16384))
    from slipkit.cli import main
    sys.argv = ["slipkit", *sys.argv[1:]]
    main()
    """
)


def test_a_full_disk_leaves_the_trial_untouched_and_no_copy(trial: Path) -> None:
    before = digest(trial)
    assert trial.stat().st_size > 16384
    proc = subprocess.run(
        [sys.executable, "-c", FULL_DISK, "mark", str(trial), "--bad", "--note", "x"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr and len(errors) == 1, proc.stderr
    assert f"cannot mark {trial}" in errors[0] and "the trial is unchanged" in errors[0]
    assert digest(trial) == before
    assert sorted(os.listdir(trial.parent)) == ["t.mcap"]
