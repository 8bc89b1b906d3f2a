"""The MCAP cache of ``replay run``: a telemetry file's ingest, reused only while nothing it
depends on has changed.

An entry is keyed by a SHA-256 over everything the data depend on — the input's bytes, the
column map's and the IMU profile's *contents*, the seed, the output rate and the source of the
code that synthesises them (:func:`code_digest`) — and the key is stored in the MCAP's ``run``
metadata. An entry is served only when its file reads back whole (a truncated or
foreign MCAP is rebuilt) and carries the same key; an edited profile, map or input, or a new
version of ingest, rebuilds it. Entries sit beside the input (``NAME-PROFILE-seedN.mcap``);
where that folder is not writable (read-only storage), in the user cache folder
(:func:`user_cache_dir`), where the oldest entries are removed beyond :data:`CACHE_CAP_BYTES`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
from pathlib import Path

from foundation.input_files import read_bytes
from fusion.streams import Streams
from ingest.segments import part_metadata, split_streams

#: bytes the user cache folder may hold before its oldest entries go (env REPLAY_CACHE_MAX_GB)
CACHE_CAP_BYTES = int(float(os.environ.get("REPLAY_CACHE_MAX_GB", "5")) * 1e9)
#: what a damaged entry's message says (a long flight's chunks are read, and checked, only as
#: the filter reaches them: past the lookup, which rebuilds an entry it finds damaged)
REBUILD_FIX = "It is replay's cache entry of the input: run again with --rebuild to write it anew."
#: the packages whose source decides what ingest writes
_CODE = ("ingest", "fusion")


def user_cache_dir() -> Path:
    """``$REPLAY_CACHE_DIR``, else ``$XDG_CACHE_HOME/replay``, else ``~/.cache/replay``."""
    if os.environ.get("REPLAY_CACHE_DIR"):
        return Path(os.environ["REPLAY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "replay"


@functools.cache
def code_digest() -> str:
    """SHA-256 over the Python source of ingest and fusion (a new version rebuilds the cache)."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for package in _CODE:
        for path in sorted((root / package).rglob("*.py")):
            h.update(path.relative_to(root).as_posix().encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def file_digest(path: Path, what: str) -> str:
    """SHA-256 of an input file's bytes; a missing, unreadable or folder path is one paragraph
    (:func:`foundation.input_files.read_bytes`)."""
    return hashlib.sha256(read_bytes(path, what)).hexdigest()


def columns_digest(columns: str | Path | None) -> str | None:
    """SHA-256 of the column map's bytes (None without a map): an MCAP made with another map
    is not the same ingest, even of the same file."""
    if columns is None:
        return None
    from ingest.column_map import load_column_map

    source = load_column_map(columns).source
    return file_digest(Path(source), "the column map") if source else None


def cache_key(
    source: Path,
    columns: str | Path | None,
    imu: str | Path,
    seed: int,
    rate_hz: float,
    aircraft: str | None = None,
) -> str:
    """The key of one ingest: SHA-256 of its inputs' contents and settings."""
    from fusion.profile import load_profile

    doc = {
        "input": file_digest(Path(source), "the telemetry file"),
        "columns": columns_digest(columns),
        "profile": file_digest(Path(load_profile(imu).source), "the profile"),
        "seed": seed,
        "rate_hz": rate_hz,
        "aircraft": aircraft,
        "code": code_digest(),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _slug(imu: str | Path) -> str:
    """A file-name-safe name of a profile (``prof/my.toml`` -> ``my``)."""
    name = Path(str(imu)).stem if str(imu).endswith(".toml") else str(imu)
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "profile"


def cache_path(source: Path, imu: str | Path, seed: int, key: str) -> Path:
    """Where the entry of ``source`` goes: beside it, or in :func:`user_cache_dir` when its
    folder is not writable."""
    name = f"{source.stem}-{_slug(imu)}-seed{seed}"
    if os.access(source.resolve().parent, os.W_OK):
        return source.with_name(f"{name}.mcap")
    return user_cache_dir() / f"{name}-{key[:16]}.mcap"


def lookup(path: Path, key: str) -> list[Streams] | None:
    """The streams of every segment of the entry at ``path`` if it reads back whole and every
    segment carries ``key``; else None (to be rebuilt). A flight longer than
    :data:`ingest.mcap_blocks.HOLD_STEPS` comes as streams read a block at a time: its index
    and small topics are checked here, its 100 Hz chunks when the filter reads them."""
    from foundation.errors import InputError
    from ingest.mcap_blocks import HOLD_STEPS
    from ingest.mcap_read import read_mcap, read_metadata

    if not path.exists():
        return None
    try:
        # a stale entry is told from its metadata alone, without reading its messages
        if any(
            part.get("run", {}).get("cache_key") != key
            for part in part_metadata(read_metadata(path))
        ):
            return None
        parts = split_streams(read_mcap(path, HOLD_STEPS, REBUILD_FIX))
    except InputError:  # truncated, damaged or not ours
        return None
    if any(p.metadata.get("run", {}).get("cache_key") != key for p in parts):
        return None
    return parts


def entries(folder: Path | None = None) -> list[Path]:
    """The MCAP files in the user cache folder, oldest first."""
    folder = folder or user_cache_dir()
    if not folder.is_dir():
        return []
    return sorted(folder.glob("*.mcap"), key=lambda p: p.stat().st_mtime)


def prune(cap: int = CACHE_CAP_BYTES, folder: Path | None = None) -> list[Path]:
    """Remove the oldest entries of the user cache folder until it holds at most ``cap`` bytes;
    returns the removed files."""
    files = entries(folder)
    total = sum(p.stat().st_size for p in files)
    removed = []
    for p in files:
        if total <= cap:
            break
        total -= p.stat().st_size
        p.unlink(missing_ok=True)
        removed.append(p)
    return removed
