"""Read a recording back by entity path, through rerun-sdk's own reader (``rerun.chunk``).

``load(path, "filter/sigma/**")`` gives a DataFrame indexed by ``flight_time`` seconds, one
column per series: an entity with k > 1 series (a block's components, an error and its band)
becomes the columns ``<entity>/<series name>``, an entity with one series the column
``<entity>``. Patterns are globs on those names: ``*`` within one path segment, ``**`` across
segments; a leading ``/`` is optional.

Only the chunks of matching entities are loaded (``RrdReader.store()`` reads the file's
manifest, ``stream().filter(content=...)`` the chunks), and each chunk is taken as the Arrow
record batch rerun gives (``Chunk.to_record_batch``). That is 20 times faster here than the
DataFusion view (``ChunkStore.reader``), which joins every entity on the timeline (0.7 s
against 0.03 s for the 44 filter entities of a 3 h run). Where an entity holds two values
at one time, the one logged last wins, as in the viewer.
"""

from __future__ import annotations

import json
import re
import warnings
from collections import defaultdict
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
from numpy.typing import NDArray
from rerun.catalog import Schema
from rerun.chunk import RrdReader

from foundation.errors import InputError
from recordings import EVENTS, METADATA, TIMELINE

SCALARS = "Scalars:scalars"
SERIES_NAMES = ("SeriesLines:names", "SeriesPoints:names")
TENSOR = "Tensor:data"
TEXT_DOCUMENT = "TextDocument:text"
TEXT_LOG, TEXT_LEVEL = "TextLog:text", "TextLog:level"
STATE_CHANGE = "StateChange:state"
NANOSECONDS = 1e9
INDEX_NAME = "t"


class Tensors(NamedTuple):
    """A tensor entity over time: ``t`` (S,) seconds and ``data`` (S, ...)."""

    t: NDArray
    data: NDArray


class Chunks(NamedTuple):
    """The record batches of one entity: static ones and those on ``flight_time``."""

    static: list[pa.RecordBatch]
    temporal: list[pa.RecordBatch]


def glob_regex(pattern: str) -> re.Pattern[str]:
    """``**`` any run of segments, ``*`` and ``?`` within one segment; no leading ``/``."""
    tokens = re.split(r"(\*\*|\*|\?)", pattern.strip("/"))
    wild = {"**": ".*", "*": "[^/]*", "?": "[^/]"}
    return re.compile("".join(wild.get(tok, re.escape(tok)) for tok in tokens))


def _seconds(ns: pa.Array | pa.ChunkedArray) -> NDArray:
    """duration[ns] -> float seconds."""
    return ns.cast(pa.int64()).to_numpy() / NANOSECONDS


def _matrix(cells: pa.Array) -> NDArray:
    """(rows, k) float64 from list cells; NaN rows where a cell is null or short."""
    lengths = pc.fill_null(pc.list_value_length(cells), 0).to_numpy()
    k = int(lengths.max(initial=0))
    if (lengths == k).all():
        # The common case, every row filled: one reshape of the flat values.
        return cells.flatten().to_numpy(zero_copy_only=False).reshape(len(cells), k)
    full = lengths == k
    out = np.full((len(cells), k), np.nan)
    out[full] = cells.filter(pa.array(full)).flatten().to_numpy(zero_copy_only=False).reshape(-1, k)
    return out


def _latest_per_time(t: NDArray) -> NDArray:
    """Indices that sort ``t`` and keep, for a repeated time, the row logged last."""
    order = np.argsort(t, kind="stable")
    ts = t[order]
    keep = np.append(ts[1:] != ts[:-1], True)
    return order[keep]


def _tensor_values(cells: pa.Array) -> NDArray:
    """(rows, *shape) from ``Tensor:data`` list cells (one tensor per row)."""
    tensors = cells.flatten()
    shape = tuple(tensors.field("shape")[0].as_py())
    buffer = tensors.field("buffer")
    codes = np.unique(buffer.type_codes.to_numpy())
    if len(codes) != 1:
        raise ValueError("tensors of mixed element types on one entity")
    child = buffer.field(list(buffer.type.type_codes).index(int(codes[0])))
    offsets = buffer.offsets.to_numpy()
    if len(child) != len(offsets) or (offsets != np.arange(len(offsets))).any():
        child = child.take(pa.array(offsets))
    return child.flatten().to_numpy(zero_copy_only=False).reshape((len(tensors), *shape))


#: what rerun-sdk's reader says (RuntimeError text) for each kind of bad file, and ours
UNREADABLE = (
    ("Not an RRD file", "it is not a Rerun recording (.rrd): {kind}."),
    ("too small", "the file is empty or too short to be a recording."),
    ("exceeds file size", "the recording is cut short (truncated: a copy or a run interrupted)."),
    ("no footer", "the recording is cut short (it has no footer: a copy or a run interrupted)."),
)
#: the first bytes of files people pass instead of a recording
FILE_KINDS = ((b"\x89MCAP", "it is an MCAP file (`replay run` takes it as input and records it)"),)


def file_kind(head: bytes) -> str:
    """What the first bytes of a file suggest it is, in words."""
    for magic, kind in FILE_KINDS:
        if head.startswith(magic):
            return kind
    try:
        line = head.decode("utf-8").splitlines()[0]
    except (UnicodeDecodeError, IndexError):
        return f"it starts with the bytes {head[:8]!r}"
    return f"it is text (a CSV?) starting {line[:40]!r}"


HEAD_BYTES = 256
UNREADABLE_FIX = "Give the .rrd that `replay run` wrote, whole (`replay run INPUT` makes one)."


def open_reader(path: Path) -> RrdReader:
    """rerun's reader of ``path``, or an :class:`InputError` naming what is wrong."""
    if not path.is_file():
        what = "it is a directory." if path.is_dir() else "the file does not exist."
        raise InputError(what, "Check the path.", path=path)
    try:
        with warnings.catch_warnings():
            # a file without its footer warns first, then fails in store(): one message, ours
            warnings.simplefilter("ignore")
            return RrdReader(path)
    except (RuntimeError, ValueError, OSError) as exc:
        raise unreadable(path, exc) from None


def unreadable(path: Path, exc: Exception) -> InputError:
    """The :class:`InputError` for a file rerun cannot read, from its message."""
    text = str(exc)
    for key, what in UNREADABLE:
        if key in text:
            with path.open("rb") as f:
                kind = file_kind(f.read(HEAD_BYTES))
            return InputError(what.format(kind=kind), UNREADABLE_FIX, path=path)
    return InputError(f"it cannot be read as a recording ({text}).", UNREADABLE_FIX, path=path)


class Recording:
    """An open ``.rrd``: the manifest is read once, chunks on demand.

    Parameters
    ----------
    path : str or Path
        A recording written by :func:`recordings.rrd.write`.

    Raises
    ------
    InputError
        When ``path`` is missing or is not a whole ``.rrd`` (another format, empty, truncated).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader = open_reader(self.path)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self._lazy = self._reader.store()
        except (RuntimeError, ValueError, OSError) as exc:
            raise unreadable(self.path, exc) from None

    @cached_property
    def stores(self) -> list:
        """The file's stores (``application_id``, ``recording_id``, ``kind``)."""
        return list(self._reader.recordings())

    @cached_property
    def schema(self) -> Schema:
        """The manifest's schema (entity paths and their components)."""
        return self._lazy.schema()

    @cached_property
    def entities(self) -> list[str]:
        """Every entity path, without the leading ``/``."""
        return [e.lstrip("/") for e in self.schema.entity_paths()]

    def has(self, entity: str, component: str) -> bool:
        """Whether ``entity`` holds ``component`` (e.g. ``Scalars:scalars``)."""
        return self.schema.column_for(f"/{entity}", component) is not None

    def chunks(self, entities: list[str]) -> dict[str, Chunks]:
        """The record batches of ``entities`` (exact paths), nothing else read."""
        out: dict[str, Chunks] = defaultdict(lambda: Chunks([], []))
        stream = self._lazy.stream().filter(content=[f"/{e}" for e in entities])
        for chunk in stream.to_chunks():
            parts = out[chunk.entity_path.lstrip("/")]
            target = parts.static if chunk.is_static else parts.temporal
            target.append(chunk.to_record_batch())
        return out

    def candidates(self, pattern: str) -> list[str]:
        """Entities that match ``pattern`` or hold series that may match it."""
        pattern = pattern.strip("/")
        whole = glob_regex(pattern)
        parent = glob_regex(pattern.rsplit("/", 1)[0]) if "/" in pattern else None
        return [
            e
            for e in self.entities
            if whole.fullmatch(e) or (parent is not None and parent.fullmatch(e))
        ]

    def load(self, pattern: str) -> pd.DataFrame:
        """Scalar series matching ``pattern`` as a DataFrame indexed by flight_time seconds.

        Parameters
        ----------
        pattern : str
            A glob on entity paths or series columns, e.g. ``nav_error/*``,
            ``filter/sigma/gyro_bias/x``, ``observability/**``.

        Returns
        -------
        pandas.DataFrame
            Index ``t`` (s), float64 columns named as described in :mod:`recordings.reader`,
            NaN where a series has no value at a time. Empty when nothing matches.
        """
        regex = glob_regex(pattern)
        entities = [e for e in self.candidates(pattern) if self.has(e, SCALARS)]
        frames = []
        chunks = self.chunks(entities)
        # Columns in entity-path order, whatever order the chunks sit in the file.
        for entity in (e for e in entities if e in chunks):
            frame = _entity_frame(entity, chunks[entity])
            keep = [c for c in frame.columns if regex.fullmatch(entity) or regex.fullmatch(c)]
            if keep:
                frames.append(frame[keep])
        return _join(frames)

    def tensor(self, entity: str) -> Tensors:
        """Every logged value of a tensor entity, stacked in time order.

        Parameters
        ----------
        entity : str
            e.g. ``filter/covariance``.

        Returns
        -------
        Tensors
            ``t`` (S,) seconds and ``data`` (S, n, n) in the logged dtype (float32).
        """
        entity = entity.strip("/")
        batches = [b for b in self.chunks([entity])[entity].temporal if TENSOR in b.schema.names]
        if not batches:
            raise KeyError(f"{entity}: no tensor in {self.path}")
        t = np.concatenate([_seconds(b.column(TIMELINE)) for b in batches])
        data = np.concatenate([_tensor_values(b.column(TENSOR)) for b in batches])
        rows = _latest_per_time(t)
        return Tensors(t[rows], data[rows])

    def text(self, entity: str) -> str:
        """The static TextDocument at ``entity``."""
        entity = entity.strip("/")
        for batch in self.chunks([entity])[entity].static:
            if TEXT_DOCUMENT in batch.schema.names:
                return batch.column(TEXT_DOCUMENT)[-1].as_py()[0]
        raise KeyError(f"{entity}: no text document in {self.path}")

    def metadata(self) -> dict:
        """The run's metadata document (properties, timings, outages, layout...)."""
        return json.loads(self.text(METADATA))

    def events(self) -> pd.DataFrame:
        """The events log: index ``t`` (s), columns ``text`` and ``level``."""
        return self._strings(EVENTS, {"text": TEXT_LOG, "level": TEXT_LEVEL})

    def states(self, entity: str) -> pd.Series:
        """A state lane (``phase/flight``, ``phase/gnss``): index ``t`` (s), the state that
        begins at each time."""
        entity = entity.strip("/")
        return self._strings(entity, {"state": STATE_CHANGE})["state"].rename(entity)

    def _strings(self, entity: str, components: dict[str, str]) -> pd.DataFrame:
        """Text components of ``entity`` over time, one column per name of ``components``."""
        batches = self.chunks([entity])[entity].temporal
        if not batches:
            return pd.DataFrame(columns=list(components), index=pd.Index([], name=INDEX_NAME))
        table = pa.Table.from_batches(batches)
        columns = {
            name: [cell[0] if cell else None for cell in table.column(component).to_pylist()]
            for name, component in components.items()
        }
        index = pd.Index(_seconds(table.column(TIMELINE)), name=INDEX_NAME)
        return pd.DataFrame(columns, index=index).sort_index(kind="stable")


def _series_names(parts: Chunks) -> list[str]:
    """The static legend names of an entity (SeriesLines or SeriesPoints), if any."""
    for batch in parts.static:
        for component in SERIES_NAMES:
            if component in batch.schema.names:
                return batch.column(component)[-1].as_py() or []
    return []


def _labels(entity: str, names: list[str], k: int) -> list[str]:
    """Column names: the entity itself for one series, ``entity/name`` for several."""
    if k == 1:
        return [entity]
    if len(names) != k:
        names = [str(j) for j in range(k)]
    return [f"{entity}/{n}" for n in names]


def _entity_frame(entity: str, parts: Chunks) -> pd.DataFrame:
    """One entity's scalars: rows in time order, one column per series."""
    batches = [b for b in parts.temporal if SCALARS in b.schema.names]
    t = np.concatenate([_seconds(b.column(TIMELINE)) for b in batches])
    cells = pa.concat_arrays([b.column(SCALARS) for b in batches])
    values = _matrix(cells)
    rows = _latest_per_time(t)
    labels = _labels(entity, _series_names(parts), values.shape[1])
    index = pd.Index(t[rows], name=INDEX_NAME)
    return pd.DataFrame(values[rows], index=index, columns=labels)


def _join(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """Side by side on the union of their times (no reindexing when all share one index)."""
    if not frames:
        return pd.DataFrame(index=pd.Index([], name=INDEX_NAME, dtype=float))
    first = frames[0].index
    if all(f.index.equals(first) for f in frames):
        return pd.concat(frames, axis=1)
    return pd.concat(frames, axis=1, join="outer").sort_index()


def load(path: str | Path, pattern: str) -> pd.DataFrame:
    """Scalar series of ``path`` matching ``pattern``; see :meth:`Recording.load`."""
    return Recording(path).load(pattern)


def load_tensor(path: str | Path, entity: str) -> Tensors:
    """A tensor entity of ``path`` as (t, data (S, n, n)); see :meth:`Recording.tensor`."""
    return Recording(path).tensor(entity)


def load_metadata(path: str | Path) -> dict:
    """The metadata document of ``path``; see :meth:`Recording.metadata`."""
    return Recording(path).metadata()
