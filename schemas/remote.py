"""Trials and datasets at fsspec URLs (s3://, gs://, az://, …): listing, cached local copies, uploads.

The trial reader works on local files (it reads a finished trial's index and then whole chunks, and
a partial one linearly), so a remote trial is first copied into a local cache and read there. A
copy is reused while the object's size and version (its ETag, or its modification time where the
store has no ETag) are unchanged, so a second pass over the same bucket downloads nothing. Local
paths never come through here: they keep their speed.

Credentials and endpoints come from the store's own configuration (for S3: the AWS variables and
files, AWS_ENDPOINT_URL for a non-AWS server such as MinIO); the protocol's fsspec package must
be installed (`pip install slipkit[cloud]` brings s3fs).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from schemas import remotecache
from schemas.errors import RemoteError

log = logging.getLogger(__name__)

TRIAL_SUFFIX = ".mcap"
#: Stores whose first path component is a bucket (container) that must exist before writing.
_BUCKET_STORES = frozenset({"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss"})


def _default_cache() -> Path:
    base = os.environ.get("SLIPKIT_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "slipkit"
    )
    return Path(base) / "remote"


@dataclass(frozen=True)
class RemoteConfig:
    """Where remote trials are cached (SLIPKIT_CACHE, else ~/.cache/slipkit), how large the cache
    may grow (SLIPKIT_CACHE_MAX, 20G by default; `schemas.remotecache`) and how fsspec opens a store."""

    cache_dir: Path = field(default_factory=_default_cache)
    storage_options: dict[str, Any] = field(default_factory=dict)  # passed to fsspec.filesystem
    cache_max_bytes: int = field(default_factory=remotecache.default_max_bytes)
    cache_min_idle_s: float = remotecache.DEFAULT_MIN_IDLE_S


@dataclass(frozen=True)
class RemoteFile:
    """An object in a store: its URL, size and version (ETag or modification time)."""

    url: str
    size: int
    version: str


def is_url(text: str | os.PathLike[str]) -> bool:
    """Whether an input names a store (`s3://…`) rather than a local path (`file://` is local)."""
    value = os.fspath(text)
    scheme, sep, _ = value.partition("://")
    return bool(sep) and scheme.isidentifier() and scheme.lower() not in ("file", "local")


def local_path(text: str) -> Path:
    """A local input as a Path (`file:///x` → /x)."""
    return Path(text[len("file://") :]) if text.startswith("file://") else Path(text)


def _describe(exc: BaseException) -> str:
    # botocore, aiohttp and fsspec raise a zoo of types; their messages are what a user can act on
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, PermissionError):
        return f"access denied ({text})"
    if isinstance(exc, FileNotFoundError):
        return f"not found ({text})"
    if isinstance(exc, ImportError):
        return f"{text}; install the protocol's fsspec package (pip install 'slipkit[cloud]' for s3://)"
    return text


@contextmanager
def _store_errors(url: str, doing: str) -> Iterator[None]:
    try:
        yield
    except RemoteError:
        raise
    except Exception as exc:  # the boundary to third-party network code: one error line for all of it
        raise RemoteError(f"{url}: cannot {doing}: {_describe(exc)}") from exc


def filesystem(url: str, config: RemoteConfig | None = None) -> tuple[Any, str]:
    """(fsspec filesystem, path inside it) of a URL."""
    import fsspec

    config = config or RemoteConfig()
    with _store_errors(url, "open the store"):
        fs, path = fsspec.core.url_to_fs(url, **config.storage_options)
    return fs, path


def _version(info: dict[str, Any]) -> str:
    for key in ("ETag", "etag", "md5Hash", "generation", "LastModified", "mtime", "last_modified"):
        if info.get(key) is not None:
            return str(info[key]).strip('"')
    return ""


def _unstrip(fs: Any, url: str, path: str) -> str:
    return str(fs.unstrip_protocol(path)) if "://" in url else path


def stat(url: str, config: RemoteConfig | None = None) -> RemoteFile:
    """Size and version of one object."""
    fs, path = filesystem(url, config)
    with _store_errors(url, "read it"):
        info = fs.info(path)
    if info.get("type") == "directory":
        raise RemoteError(f"{url}: is a folder, not a trial file")
    return RemoteFile(url, int(info.get("size") or 0), _version(info))


def list_trials(
    url: str, set_aside: Sequence[str], config: RemoteConfig | None = None
) -> tuple[list[RemoteFile], list[RemoteFile]]:
    """The trial files (*.mcap, *.mcap.partial) under a URL, and those in a set-aside folder below it.

    A URL naming one object is that object. The lists are sorted by URL.
    """
    fs, root = filesystem(url, config)
    with _store_errors(url, "list it"):
        if fs.isfile(root):
            return [stat(url, config)], []
        found = fs.find(root, detail=True)
    if not found:
        raise RemoteError(f"{url}: no such file or folder (or it is empty)")
    kept: list[RemoteFile] = []
    aside: list[RemoteFile] = []
    prefix = root.rstrip("/") + "/"
    for path, info in sorted(found.items()):
        name = path.rsplit("/", 1)[-1]
        if not (name.endswith(TRIAL_SUFFIX) or name.endswith(TRIAL_SUFFIX + ".partial")):
            continue
        item = RemoteFile(_unstrip(fs, url, path), int(info.get("size") or 0), _version(info))
        folders = path[len(prefix) :].split("/")[:-1] if path.startswith(prefix) else []
        (aside if any(f in set_aside for f in folders) else kept).append(item)
    return kept, aside


def _cache_entry(cache_dir: Path, url: str) -> Path:
    return cache_dir / hashlib.sha256(url.encode()).hexdigest()[:24]


def fetch(item: RemoteFile | str, config: RemoteConfig | None = None) -> Path:
    """A local copy of a remote object (cached; re-downloaded when its size or version changed),
    kept in the cache for as long as this process runs. Work that reads one copy and is done
    with it (a task of an export) takes `cached` instead, so the cache can evict it afterwards.

    The copy keeps the object's file name, so readers and the dataset card name the trial as the
    store does. A download is written beside the cache entry and renamed into place, so a killed
    download never leaves a copy that looks complete.
    """
    config = config or RemoteConfig()
    current = item if isinstance(item, RemoteFile) else stat(item, config)
    entry = _cache_entry(config.cache_dir, current.url)
    with remotecache.shared_lock(entry):
        remotecache.hand_out(entry)
        return _copy_in(current, entry, config)


@contextmanager
def cached(item: RemoteFile | str, config: RemoteConfig | None = None) -> Iterator[Path]:
    """A local copy of a remote object, as `fetch`, held in use (never evicted) inside the block."""
    config = config or RemoteConfig()
    current = item if isinstance(item, RemoteFile) else stat(item, config)
    entry = _cache_entry(config.cache_dir, current.url)
    with remotecache.shared_lock(entry):
        yield _copy_in(current, entry, config)


def _copy_in(current: RemoteFile, entry: Path, config: RemoteConfig) -> Path:
    """The entry's copy of `current`, downloaded unless it is already there (the caller holds the entry)."""
    name = current.url.rstrip("/").rsplit("/", 1)[-1]
    target, stamp = entry / name, entry / remotecache.STAMP
    expected = {"url": current.url, "size": current.size, "version": current.version}
    try:
        same = json.loads(stamp.read_text()) == expected
        if same and target.is_file() and target.stat().st_size == current.size:
            log.debug("cached copy of %s", current.url)
            remotecache.touch(entry)
            return target
    except (OSError, ValueError):
        pass  # no or unreadable stamp: download again
    fs, path = filesystem(current.url, config)
    remotecache.make_room(
        config.cache_dir, current.size, config.cache_max_bytes, entry, config.cache_min_idle_s
    )
    try:
        _download(fs, path, current, entry, target)
        stamp.write_text(json.dumps(expected))
    except OSError as exc:
        raise RemoteError(f"{current.url}: cannot keep a local copy: {exc.strerror or exc}") from exc
    finally:
        remotecache.arrived(entry)
    log.info("downloaded %s (%d bytes)", current.url, current.size)
    return target


def _download(fs: Any, path: str, current: RemoteFile, entry: Path, target: Path) -> None:
    """The object into `target`, through a temporary name (a killed download never looks complete)."""
    fd, part = tempfile.mkstemp(dir=entry, prefix=".download-")
    os.close(fd)
    try:
        with _store_errors(current.url, "download it"):
            fs.get_file(path, part)
        size = os.path.getsize(part)
        if size != current.size:
            raise RemoteError(f"{current.url}: downloaded {size} bytes, the store lists {current.size}")
        os.replace(part, target)
    finally:
        if os.path.exists(part):
            os.unlink(part)


def occupied_destination(url: str, last: str, config: RemoteConfig | None = None) -> str | None:
    """Why a new dataset cannot go to `url` ("a file", "a dataset", "an incomplete dataset": files
    but no `last`, the card an upload writes last), or None when nothing is stored there yet."""
    fs, path = filesystem(url, config)
    with _store_errors(url, "check the destination"):
        bucket = path.split("/", 1)[0]
        if url.split("://", 1)[0] in _BUCKET_STORES:
            try:
                fs.info(bucket)  # exists() says False for a bucket we may not see: access denied
            except FileNotFoundError:
                raise RemoteError(f"{url}: the bucket {bucket!r} does not exist (create it first)") from None
        if fs.isfile(path):
            return "a file"
        if not fs.exists(path) or not fs.find(path):
            return None
        return "a dataset" if fs.isfile(f"{path.rstrip('/')}/{last}") else "an incomplete dataset"


def upload_dataset(local_dir: Path, url: str, last: str, config: RemoteConfig | None = None) -> int:
    """Copy a finished local dataset to a URL, file `last` (the card) after every other file.

    A store has no atomic rename, so the card is what marks a dataset complete: if an upload
    fails, what was uploaded is removed (best effort) and the card was never written. Returns the
    bytes uploaded.
    """
    fs, root = filesystem(url, config)
    files = sorted(p for p in local_dir.rglob("*") if p.is_file())
    files.sort(key=lambda p: p.relative_to(local_dir).as_posix() == last)  # stable: the card goes last
    done: list[str] = []
    total = 0
    try:
        with _store_errors(url, "upload the dataset"):
            for p in files:
                dest = f"{root.rstrip('/')}/{p.relative_to(local_dir).as_posix()}"
                fs.put_file(str(p), dest)
                done.append(dest)
                total += p.stat().st_size
    except RemoteError as failed:
        left = 0
        for dest in done:
            try:
                fs.rm_file(dest)
            except Exception as exc:  # cleaning up after a failed upload: report, keep the first error
                log.info("could not remove %s after the failed upload: %s", dest, exc)
                left += 1
        if left:
            raise RemoteError(
                f"{failed}; {left} of the {len(done)} files already uploaded could not be removed "
                f"(no {last}: the dataset is marked incomplete); delete {url} before exporting there again"
            ) from failed
        raise
    return total
