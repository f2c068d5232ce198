"""McapWriter: its files read back with the mcap library exactly as written, singly or in batches."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader

from schemas.mcapindex import channel_bytes
from schemas.mcapwrite import McapWriter

Written = list[tuple[str, int, int, bytes]]  # topic, sequence, log time, data


def _write(
    path: Path, plan: list[tuple[str, int, int, int]], *, chunk_size: int, compression: str
) -> Written:
    """plan: (topic, batch size, payload size (0 = mixed sizes), first log time)."""
    written: Written = []
    sequences: dict[str, int] = {}
    channels: dict[str, int] = {}
    rng = np.random.default_rng(1)
    with path.open("wb") as f:
        w = McapWriter(f, chunk_size=chunk_size, compression=compression)  # type: ignore[arg-type]
        w.start(profile="ros2", library="test")
        w.add_metadata("before", {"k": "v"})
        for topic, n, size, t0 in plan:
            if topic not in channels:
                schema = w.register_schema(f"pkg/msg/{topic.strip('/')}", "ros2msg", b"int32 x")
                channels[topic] = w.register_channel(topic, "cdr", schema)
            seq = sequences.get(topic, 0)
            sizes = [size or int(rng.integers(1, 40)) for _ in range(n)]
            payloads = [rng.integers(0, 256, s, dtype=np.uint8).tobytes() for s in sizes]
            times = [t0 + 7 * k for k in range(n)]
            if size:
                rows = np.frombuffer(b"".join(payloads), dtype=np.uint8).reshape(n, size)
                w.add_messages(channels[topic], first_sequence=seq, log_times=times, payloads=rows)
            else:
                w.add_messages(channels[topic], first_sequence=seq, log_times=times, payloads=payloads)
            written += [(topic, seq + k, times[k], payloads[k]) for k in range(n)]
            sequences[topic] = seq + n
        w.flush()
        w.add_metadata("after", {"n": str(len(written))})
        w.finish()
    return written


def _read(path: Path) -> Written:
    with path.open("rb") as f:
        reader = make_reader(f)
        return [
            (channel.topic, message.sequence, message.log_time, message.data)
            for _, channel, message in reader.iter_messages(log_time_order=False)
        ]


PLAN = [
    ("/a", 1, 10, 1_000),
    ("/a", 500, 10, 2_000),
    ("/b", 300, 0, 1_500),
    ("/c", 1, 3, 900),
    ("/a", 1, 10, 9_000),
    ("/b", 2000, 52, 10_000),
]


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_messages_metadata_and_summary_read_back(tmp_path: Path, compression: str) -> None:
    path = tmp_path / "t.mcap"
    written = _write(path, PLAN, chunk_size=4096, compression=compression)
    got = _read(path)
    assert sorted(got) == sorted(written)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        stats = summary.statistics
        assert stats.message_count == len(written)
        assert stats.message_start_time == min(w[2] for w in written)
        assert stats.message_end_time == max(w[2] for w in written)
        by_topic = {c.topic: c.id for c in summary.channels.values()}
        for topic, cid in by_topic.items():
            assert stats.channel_message_counts[cid] == sum(1 for w in written if w[0] == topic)
        assert stats.chunk_count == len(summary.chunk_indexes) > 3
        assert {m.name: m.metadata for m in reader.iter_metadata()} == {
            "before": {"k": "v"},
            "after": {"n": str(len(written))},
        }


def test_linear_scan_validates_crcs_and_indexes_point_at_messages(tmp_path: Path) -> None:
    path = tmp_path / "t.mcap"
    written = _write(path, PLAN, chunk_size=2048, compression="zstd")
    data = path.read_bytes()
    records = list(StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    indexes = [r for r in records if isinstance(r, MessageIndex)]
    assert chunks and indexes
    assert sum(len(i.records) for i in indexes) == len(written)
    # every channel's payloads, gathered through the indexes, in write order
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    # the caches one reader shares across its channels (chunks decompressed and joined once)
    payloads: dict[int, bytes] = {}
    joined: dict[tuple[int, ...], np.ndarray] = {}
    for channel in [c for c in summary.channels.values() for _ in range(2)]:  # a miss, then a hit
        expected = [w for w in written if w[0] == channel.topic]
        sizes = {len(w[3]) for w in expected}
        if len(sizes) != 1:
            continue
        fresh = channel_bytes(memoryview(data), summary.chunk_indexes, channel.id)
        cached = channel_bytes(
            memoryview(data), summary.chunk_indexes, channel.id, payloads=payloads, joined=joined
        )
        for gathered in (fresh, cached):
            assert gathered.log_time_ns.tolist() == [w[2] for w in expected]
            assert [bytes(r) for r in gathered.rows] == [w[3] for w in expected]
    assert payloads and len(joined) == 1


def test_bad_batches_are_refused(tmp_path: Path) -> None:
    with (tmp_path / "t.mcap").open("wb") as f:
        w = McapWriter(f)
        w.start(profile="", library="test")
        cid = w.register_channel("/x", "cdr", w.register_schema("s", "ros2msg", b""))
        with pytest.raises(ValueError, match="payloads"):
            w.add_messages(cid, first_sequence=0, log_times=[1, 2], payloads=[b"a"])
        with pytest.raises(ValueError, match="uint8"):
            w.add_messages(cid, first_sequence=0, log_times=[1], payloads=np.zeros((1, 2), dtype=np.int16))
    with pytest.raises(ValueError, match="compression"):
        McapWriter(io.BytesIO(), compression="bz2")  # type: ignore[arg-type]


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["/a", "/b", "/c"]),
            st.integers(1, 60),
            st.integers(0, 24),
            st.integers(0, 10**12),
        ),
        min_size=1,
        max_size=12,
    ),
    st.sampled_from([1024, 1 << 20]),
)
def test_any_mix_of_singles_and_batches_round_trips(
    tmp_path_factory: pytest.TempPathFactory, plan: list[tuple[str, int, int, int]], chunk_size: int
) -> None:
    path = tmp_path_factory.mktemp("w") / "t.mcap"
    written = _write(path, plan, chunk_size=chunk_size, compression="zstd")
    assert sorted(_read(path)) == sorted(written)
