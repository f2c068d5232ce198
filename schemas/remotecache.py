"""The download cache of remote trials: one folder per object, the least recently used evicted
past a size limit (docs/scale.md, the download cache).

Layout: ``CACHE/<sha256(url)[:24]>/{NAME, source.json, .lock, .handed-out}``; the mtime of
``source.json`` is the entry's last use. Before a download, entries are removed, least recently
used first, until the new object fits under the limit (then down to 90 % of it, so the cache is
not scanned again at every download). An entry in use is never removed:

* a copy being read holds a shared `flock` on its ``.lock`` (`schemas.remote.cached`, the export's
  and the catalogue's per-trial work); eviction takes the lock exclusively without waiting and
  skips the entry when it cannot;
* a copy handed out by `schemas.remote.fetch` (a command's list of trials) holds no lock: this
  process keeps it for its lifetime, and other processes leave it alone for `min_idle_s` after it
  was handed out (its ``.handed-out`` mark), the moment between that download and its open.

A cache whose entries are all in use may pass its limit; that is logged, and nothing in use is
deleted. On Linux a copy that is open survives its removal, so a reader is never cut short.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import re
import shutil
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from schemas.errors import RemoteError

log = logging.getLogger(__name__)

#: The default limit: a few thousand 5-minute trials; set SLIPKIT_CACHE_MAX to change it.
DEFAULT_MAX_BYTES: Final = 20 * 2**30
#: How long an entry that another process fetched stays safe from eviction without a lock.
DEFAULT_MIN_IDLE_S: Final = 60.0
STAMP: Final = "source.json"
LOCK: Final = ".lock"
HANDED_OUT: Final = ".handed-out"
_UNITS: Final = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
_SIZE = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*([KMGT]?)(?:I?B)?\s*$", re.IGNORECASE)
_RESCAN_S: Final = 30.0  # other processes add entries too: trust a usage figure this long
_LOW_WATER: Final = 0.9

#: Entries this process handed out without a lock (kept while it runs).
_handed_out: set[Path] = set()
#: (bytes in the cache, when counted) per cache folder, so a download does not rescan it.
_usage: dict[Path, tuple[int, float]] = {}
#: Downloads of this process under way (entry -> bytes coming): a scan counts them whole, since
#: their files are still growing.
_incoming: dict[Path, int] = {}
#: One room-making at a time in this process (an export's threads download side by side).
_room_lock = threading.Lock()


def parse_size(text: str, where: str = "SLIPKIT_CACHE_MAX") -> int:
    """Bytes of a size such as ``20G``, ``500M``, ``1.5T`` or ``1000000`` (powers of 1024)."""
    match = _SIZE.match(text)
    if match is None:
        raise RemoteError(f"{where}: {text!r} is not a size such as 20G, 500M or 1000000 (bytes)")
    value = float(match.group(1)) * _UNITS[match.group(2).upper()]
    if value < 1:
        raise RemoteError(f"{where}: {text!r}: the cache needs room for at least one byte")
    return int(value)


def default_max_bytes() -> int:
    text = os.environ.get("SLIPKIT_CACHE_MAX")
    return DEFAULT_MAX_BYTES if not text else parse_size(text)


@dataclass(frozen=True)
class CacheEntry:
    path: Path
    size: int
    last_use: float
    handed_out_at: float  # when `fetch` last handed it out without a lock (0: never)


def entry_size(entry: Path) -> int:
    try:
        return sum(f.stat().st_size for f in os.scandir(entry) if f.is_file(follow_symlinks=False))
    except OSError:
        return 0  # removed meanwhile


def list_entries(cache_dir: Path) -> list[CacheEntry]:
    """The cache's entries, least recently used first (an entry without a stamp counts as oldest:
    an interrupted download)."""
    found: list[CacheEntry] = []
    try:
        folders = [d for d in os.scandir(cache_dir) if d.is_dir(follow_symlinks=False)]
    except FileNotFoundError:
        return []
    for folder in folders:
        path = Path(folder.path)
        found.append(CacheEntry(path, entry_size(path), _mtime(path / STAMP), _mtime(path / HANDED_OUT)))
    found.sort(key=lambda e: e.last_use)
    return found


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def touch(entry: Path) -> None:
    """Mark an entry used now (its stamp's mtime)."""
    with contextlib.suppress(OSError):  # a stamp that is not there yet: the download writes it
        os.utime(entry / STAMP)


def hand_out(entry: Path) -> None:
    """Keep an entry that a caller got without a lock: for this process's lifetime, and from other
    processes for `min_idle_s`."""
    _handed_out.add(entry)
    try:
        (entry / HANDED_OUT).touch()
    except OSError as exc:
        raise RemoteError(f"{entry.parent}: cannot use the download cache: {exc.strerror or exc}") from exc


@contextmanager
def shared_lock(entry: Path) -> Iterator[None]:
    """Hold the entry in use (a shared lock on its ``.lock``, creating the entry's folder)."""
    for _ in range(16):
        try:
            entry.mkdir(parents=True, exist_ok=True)
            fd = os.open(entry / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except FileNotFoundError:
            continue  # evicted between the mkdir and the open: make it again
        except OSError as exc:
            reason = exc.strerror or exc
            raise RemoteError(f"{entry.parent}: cannot use the download cache: {reason}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
            try:
                same = os.fstat(fd).st_ino == os.stat(entry / LOCK).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # evicted while we waited for the lock: this lock guards nothing
                continue
            yield
            return
        finally:
            os.close(fd)
    raise RemoteError(f"{entry}: the download cache entry keeps being removed under us")


def _try_remove(entry: Path) -> bool:
    """Remove an entry nobody holds; False (and nothing removed) when one does."""
    try:
        fd = os.open(entry / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return False
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                return False
            raise
        shutil.rmtree(entry, ignore_errors=True)
        return True
    finally:
        os.close(fd)


def make_room(cache_dir: Path, incoming: int, max_bytes: int, keep: Path, min_idle_s: float) -> int:
    """Evict least recently used entries so that `incoming` more bytes fit under `max_bytes`, and
    count them as coming to `keep` (the entry about to be downloaded, never removed) until
    `arrived`; returns the bytes removed. Other processes' downloads under way count at their
    current size, so the limit holds within what they are fetching at that moment."""
    with _room_lock:
        removed = _make_room(cache_dir, incoming, max_bytes, keep, min_idle_s)
        _incoming[keep] = incoming
        return removed


def arrived(entry: Path) -> None:
    """The download into `entry` ended (done or failed): its files now count as they are."""
    with _room_lock:
        _incoming.pop(entry, None)


def _make_room(cache_dir: Path, incoming: int, max_bytes: int, keep: Path, min_idle_s: float) -> int:
    now = time.monotonic()
    counted = _usage.get(cache_dir)
    if counted is not None and now - counted[1] < _RESCAN_S and counted[0] + incoming <= max_bytes:
        _usage[cache_dir] = (counted[0] + incoming, counted[1])
        return 0
    entries = list_entries(cache_dir)
    sizes = {e.path: max(e.size, _incoming.get(e.path, 0)) for e in entries}
    total = sum(sizes.values())
    if total + incoming <= max_bytes:
        _usage[cache_dir] = (total + incoming, now)
        return 0
    goal = max(0, int(max_bytes * _LOW_WATER) - incoming)
    idle_before = time.time() - min_idle_s
    removed = 0
    for entry in entries:
        if total <= goal:
            break
        held = entry.path == keep or entry.path in _handed_out or entry.path in _incoming
        if held or entry.handed_out_at > idle_before:
            continue
        if _try_remove(entry.path):
            total -= sizes[entry.path]
            removed += sizes[entry.path]
    if total + incoming > max_bytes:
        log.warning(
            "the download cache %s holds %.1f MB in use, over its limit of %.1f MB (SLIPKIT_CACHE_MAX)",
            cache_dir,
            total / 1e6,
            max_bytes / 1e6,
        )
    _usage[cache_dir] = (total + incoming, now)
    if removed:
        log.info("evicted %.1f MB from the download cache %s", removed / 1e6, cache_dir)
    return removed
