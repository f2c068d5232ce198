"""The catalogue of a collection: one Parquet row per trial file, so it is queried without opening one.

A row holds where the file is (`url`: an absolute local path or a store URL), its size, version
(local: modification time in ns; a store: its ETag), SHA-256 and health, the message count and
duration of each stream, and every field of the trial's `trial`, `rig` and `timing` metadata:
trial fields under their own names (`surface`, `speed_mps`, …), the others prefixed (`rig_unit`,
`timing_effective_rate_hz`, `timing_dropped_robot`, …), and the operator's `verdict` (`good`,
`bad`, or "" for a trial never marked). Lists are kept as JSON text.

Building it again over the same inputs reads only files that are new or whose size or version
changed; rows of files that are gone from a folder catalogued again are dropped. A selection
(`select`) refuses rows whose file changed since: a dataset is never built from a row that no
longer describes its file.
"""

from __future__ import annotations

import json
import logging
import os
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import polars as pl

from labeller.errors import CatalogError
from labeller.sources import list_trials_in, sha256_file
from schemas.errors import TrialError
from schemas.remote import RemoteConfig, RemoteFile, cached, fetch, is_url, local_path, stat
from schemas.summary import summarize

log = logging.getLogger(__name__)

#: Written into the file's Parquet metadata; a catalogue of another version is rebuilt, not merged.
CATALOG_VERSION = "1"
FILE_COLUMNS = ("url", "file_name", "size_bytes", "version", "sha256")
_PREFIXED = {"rig": "rig_", "timing": "timing_"}


@dataclass(frozen=True)
class CatalogResult:
    """A catalogue and what building it did."""

    frame: pl.DataFrame
    read: int  # files opened (new or changed)
    reused: int  # rows kept from the previous catalogue
    removed: int  # rows dropped: their file is gone
    set_aside: int  # files left out (in aborted/ or rejected/)


def _slug(topic: str) -> str:
    return re.sub(r"[^0-9a-zA-Z]+", "_", topic).strip("_")


def _cell(value: Any) -> Any:
    if isinstance(value, list | tuple | dict):
        return json.dumps(value, sort_keys=True)
    return value


def _flatten(name: str, values: dict[str, Any]) -> dict[str, Any]:
    prefix = _PREFIXED.get(name, "")
    out: dict[str, Any] = {}
    for key, value in values.items():
        if (
            isinstance(value, dict)
            and name == "timing"
            and all(isinstance(v, int | float) for v in value.values())
        ):
            out.update({f"{prefix}{key}_{_slug(str(k))}": v for k, v in sorted(value.items())})
        else:
            out[f"{prefix}{key}"] = _cell(value)
    return out


def describe_trial(path: Path, *, url: str, version: str) -> dict[str, Any]:
    """One catalogue row for a local trial file (a remote one's local copy, named by its `url`)."""
    row: dict[str, Any] = {
        "url": url,
        "file_name": url.rstrip("/").rsplit("/", 1)[-1],
        "size_bytes": path.stat().st_size,
        "version": version,
        "sha256": sha256_file(path),
    }
    try:
        summary = summarize(path, check_crc=True)
    except (TrialError, OSError) as exc:
        reason = str(exc).replace(f"{path}: ", "").replace(str(path), row["file_name"])
        return {**row, "health": "unreadable", "healthy": False, "problems": reason, "verdict": ""}
    row |= {
        "health": summary.health,
        "crc": summary.crc,
        "healthy": summary.health != "partial" and not summary.problems and not summary.torn_tail,
        "problems": "; ".join(summary.problems),
        "duration_s": max((t.duration_s for t in summary.topics), default=0.0),
        "verdict": _verdict(summary.metadata.get("review", {})),
    }
    for t in summary.topics:
        row[f"messages_{_slug(t.topic)}"] = t.messages
        row[f"duration_s_{_slug(t.topic)}"] = t.duration_s
    for name in ("trial", "rig", "timing"):
        row |= _flatten(name, summary.metadata.get(name, {}))
    return row


def _verdict(review: dict[str, Any]) -> str:
    """The review's verdict ("" when unmarked), so `--where "verdict != 'bad'"` keeps those too."""
    verdict = review.get("verdict", "")
    return verdict if isinstance(verdict, str) else ""


def _local_version(path: Path) -> tuple[str, int, str]:
    resolved = path.resolve()
    st = resolved.stat()
    return str(resolved), st.st_size, str(st.st_mtime_ns)


def read_catalog(path: Path | str, remote: RemoteConfig | None = None) -> pl.DataFrame:
    """A catalogue written by `write_catalog` (local or at a URL)."""
    source = fetch(str(path), remote) if is_url(path) else local_path(str(path))
    try:
        frame = pl.read_parquet(source)
    except (OSError, pl.exceptions.PolarsError) as exc:
        raise CatalogError(f"{path}: not a readable catalogue ({exc})") from exc
    missing = [c for c in FILE_COLUMNS if c not in frame.columns]
    if missing:
        raise CatalogError(f"{path}: not a slipkit catalogue (no {', '.join(missing)} column)")
    return frame


def _under(url: str, roots: Sequence[str]) -> bool:
    return any(url == r or url.startswith(r.rstrip("/") + "/") for r in roots)


def build_catalog(
    inputs: Sequence[Path | str],
    previous: pl.DataFrame | None = None,
    *,
    include_set_aside: bool = False,
    remote: RemoteConfig | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> CatalogResult:
    """Catalogue the trial files of `inputs`, reusing `previous` rows of unchanged files."""
    listing = list_trials_in(inputs, include_set_aside=include_set_aside, remote=remote)
    items: list[tuple[str, int, str, Path | RemoteFile]] = []
    for p in listing.local:
        try:
            url, size, version = _local_version(p)
        except OSError as exc:
            raise CatalogError(f"{p}: cannot be read ({exc.strerror or exc})") from exc
        items.append((url, size, version, p))
    items += [(f.url, f.size, f.version, f) for f in listing.remote]
    known: dict[str, dict[str, Any]] = {}
    if previous is not None:
        known = {r["url"]: r for r in previous.iter_rows(named=True)}
    rows: list[dict[str, Any]] = []
    read = reused = 0
    for k, (url, size, version, source) in enumerate(items):
        old = known.get(url)
        # a row from before the verdict column is read again: a null verdict would fail every
        # `verdict != 'bad'` (SQL's null is neither equal nor unequal)
        unchanged = old is not None and (old["size_bytes"], old["version"]) == (size, version)
        if old is not None and unchanged and old.get("verdict") is not None:
            rows.append(old)
            reused += 1
        else:
            if isinstance(source, Path):
                rows.append(describe_trial(source, url=url, version=version))
            else:
                with cached(source, remote) as local:  # evictable once described
                    rows.append(describe_trial(local, url=url, version=version))
            read += 1
        if progress is not None:
            progress(url, k + 1, len(items))
    listed = {url for url, *_ in items}
    roots = [str(local_path(str(i)).resolve()) if not is_url(i) else str(i) for i in inputs]
    kept_elsewhere = [r for u, r in known.items() if u not in listed and not _under(u, roots)]
    removed = sum(1 for u in known if u not in listed and _under(u, roots))
    frame = _frame(rows + kept_elsewhere)
    return CatalogResult(frame, read, reused, removed, len(listing.set_aside))


def _frame(rows: Iterable[dict[str, Any]]) -> pl.DataFrame:
    parts = [pl.DataFrame([r], infer_schema_length=None) for r in rows]
    if not parts:
        return pl.DataFrame({c: [] for c in FILE_COLUMNS})
    frame = pl.concat(parts, how="diagonal_relaxed")
    first = [c for c in FILE_COLUMNS if c in frame.columns]
    return frame.select(first + sorted(c for c in frame.columns if c not in first)).sort("url")


def write_catalog(frame: pl.DataFrame, path: Path) -> None:
    """Write a catalogue atomically (a killed run leaves the old file intact)."""
    part = path.with_name(f".{path.name}.writing")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        frame.write_parquet(part, metadata={"slipkit_catalog": CATALOG_VERSION})
        os.replace(part, path)
    except OSError as exc:
        part.unlink(missing_ok=True)
        raise CatalogError(f"{path}: cannot write the catalogue: {exc.strerror or exc}") from exc


def query(frame: pl.DataFrame, where: str | None) -> pl.DataFrame:
    """The rows matching an SQL condition over the catalogue's columns (polars SQL)."""
    if not where:
        return frame
    try:
        return pl.SQLContext(trials=frame).execute(f"SELECT * FROM trials WHERE {where}", eager=True)
    except pl.exceptions.ColumnNotFoundError as exc:
        known = ", ".join(c for c in frame.columns if not c.startswith(("messages_", "duration_s_")))
        missing = _first_line(exc).split(";")[0]
        raise CatalogError(f"--where: {missing}; the catalogue's columns: {known}") from exc
    except (pl.exceptions.PolarsError, ValueError) as exc:
        raise CatalogError(f"--where {where!r} is not a valid condition: {_first_line(exc)}") from exc


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


def check_unchanged(rows: pl.DataFrame, remote: RemoteConfig | None = None) -> list[str]:
    """The selected rows' URLs, after checking each file still has its catalogued size and version.

    CatalogError names every file that changed or vanished since it was catalogued.
    """
    stale: list[str] = []
    for url, size, version in rows.select("url", "size_bytes", "version").iter_rows():
        try:
            if is_url(url):
                now = stat(url, remote)
                current = (now.size, now.version)
            else:
                _, s, v = _local_version(Path(url))
                current = (s, v)
        except (OSError, TrialError) as exc:
            stale.append(f"{url} ({exc.strerror if isinstance(exc, OSError) and exc.strerror else 'gone'})")
            continue
        if current != (size, version):
            stale.append(f"{url} (size {size} → {current[0]})" if current[0] != size else f"{url} (modified)")
    if stale:
        shown = "; ".join(stale[:5]) + (f"; and {len(stale) - 5} more" if len(stale) > 5 else "")
        raise CatalogError(
            f"{len(stale)} catalogued trial(s) changed since they were catalogued: {shown}; "
            "run `slipkit catalog` again"
        )
    return [str(u) for u in rows.get_column("url").to_list()]


def check_hashes(rows: pl.DataFrame, exported: Iterable[tuple[str, str]]) -> None:
    """Every exported (file name, SHA-256) must be a selected catalogue row's: the bytes exported
    are the bytes catalogued (a file rewritten with the same size and time is caught here)."""
    catalogued = set(rows.select("file_name", "sha256").iter_rows())
    wrong = [name for name, digest in exported if (name, digest) not in catalogued]
    if wrong:
        raise CatalogError(
            f"{len(wrong)} trial(s) differ from their catalogued SHA-256: {', '.join(wrong[:5])}; "
            "run `slipkit catalog` again"
        )


__all__ = [
    "CATALOG_VERSION",
    "CatalogResult",
    "build_catalog",
    "check_hashes",
    "check_unchanged",
    "describe_trial",
    "query",
    "read_catalog",
    "write_catalog",
]
