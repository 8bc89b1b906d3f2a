"""Segments: a record with gaps too long to bridge is replayed piece by piece.

Rules
-----
* A *gap* is a time step longer than ``GAP_FACTOR`` (10) x the median step. A gap of at most
  ``GAP_MAX_S`` (10 s) is bridged: the trajectory splines interpolate across it and the reader
  warns, naming the lines. A longer gap is never interpolated: it ends a *segment*.
* Each segment is ingested on its own, exactly as if it were a file of its own: its own
  trajectory fit, its own IMU and GNSS synthesis with seed ``seed + i`` for segment ``i``
  (counted from 0), so the instrument errors are drawn afresh, as after a power cycle.
* ``replay run`` processes the segments in time order and re-initialises the filter at the
  start of each one: a stationary alignment when the segment starts at rest, else the first
  sample with the profile's ``[initial]`` uncertainty (with a warning saying so). Instrument
  estimates are not carried across a break: the errors were redrawn.
* Times stay on the file's time scale, seconds since the file's first kept sample (so
  ``Telemetry.t[0]`` of a later segment is not 0): outage windows (``--outage-start``) and the
  recording's timeline refer to the whole file, and the recording shows the breaks as gaps.
* A segment shorter than ``MIN_SEGMENT_S`` (60 s) or with fewer than ``MIN_SEGMENT_SAMPLES``
  samples is skipped with a warning naming its lines: too short for a filter to converge, and
  for the splines to say anything about the motion. If no segment is left, the file is
  rejected.
* Several legs in one file are several segments when the recording stopped between them (a gap
  of more than 10 s). Legs recorded continuously through a ground stop stay one segment: the
  GNSS-aided filter carries on through the stop.
* MCAP: ``replay ingest`` and the cache of ``replay run`` write one file, whatever the number
  of segments: the segments' streams follow each other in time on the same topics, and the
  metadata record ``segments`` lists each one's sample counts and its own metadata (seed,
  drawn errors, fit), :func:`join_streams`; :func:`split_streams` cuts them apart again. The
  metadata ``run`` of each segment records ``segment`` and ``segments``.
* The recording of a run over several segments holds all of them, concatenated in time
  (:func:`concat_results`); its properties list the segments and how each one started.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from foundation.errors import InputError
from fusion.result import Event, RunResult
from fusion.streams import Streams

if TYPE_CHECKING:  # the reader (and pandas) only where the cache misses
    from fusion.profile import Profile
    from ingest.telemetry import Telemetry

#: s; the shortest segment worth a filter start (convergence alone takes minutes)
MIN_SEGMENT_S = 60.0
#: samples; fewer cannot constrain a quintic spline with a third-difference penalty
MIN_SEGMENT_SAMPLES = 10

_SEGMENT_FIELDS = ("t", "lat", "lon", "h", "v_n", "euler", "f_b", "w_b", "line")


def _lines_span(tel: Telemetry, a: int, b: int) -> str:
    return f"lines {int(tel.line[a])}-{int(tel.line[b - 1])}"


def split_segments(tel: Telemetry) -> list[Telemetry]:
    """Cut the telemetry at its breaks (``Telemetry.breaks``) into segments worth replaying.

    Parameters
    ----------
    tel : Telemetry
        Read with ``split=True``.

    Returns
    -------
    list of Telemetry
        In time order, each with the arrays of its samples (times on the file's scale). The
        file's warnings and a sentence about the split go with the first segment, so that they
        are reported once.

    Raises
    ------
    InputError
        When no segment is long enough to replay.
    """
    starts = np.r_[0, np.asarray(tel.breaks, dtype=np.int64)]
    stops = np.r_[starts[1:], len(tel)]
    if starts.size == 1:
        return [tel]
    kept: list[tuple[int, int]] = []
    skipped: list[str] = []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        duration = float(tel.t[b - 1] - tel.t[a])
        if b - a < MIN_SEGMENT_SAMPLES or duration < MIN_SEGMENT_S:
            skipped.append(f"{_lines_span(tel, a, b)} ({b - a} samples, {duration:.0f} s)")
        else:
            kept.append((a, b))
    gaps = ", ".join(
        f"{float(tel.t[k] - tel.t[k - 1]):.0f} s after line {int(tel.line[k - 1])}"
        for k in tel.breaks.tolist()
    )
    if not kept:
        raise InputError(
            f"the record falls apart at {starts.size - 1} gap(s) longer than the bridgeable "
            f"10 s ({gaps}) into pieces that are all shorter than {MIN_SEGMENT_S:g} s or "
            f"{MIN_SEGMENT_SAMPLES} samples: {'; '.join(skipped)}.",
            "Check the time column (its unit: [units] time_s in the column map), or give a "
            "record with at least a minute of continuous samples.",
            path=tel.source,
        )
    text = (
        f"{tel.source}: the record has {starts.size - 1} gap(s) too long to bridge ({gaps}): "
        f"it is split into {len(kept)} segment(s) replayed one after the other "
        f"({'; '.join(_lines_span(tel, a, b) for a, b in kept)}); the filter starts again at "
        "each one and nothing is interpolated across a gap."
    )
    if skipped:
        text += (
            f" Skipped as shorter than {MIN_SEGMENT_S:g} s or {MIN_SEGMENT_SAMPLES} samples: "
            f"{'; '.join(skipped)}."
        )
    out = []
    for i, (a, b) in enumerate(kept):
        sl = slice(a, b)
        arrays = {
            name: (None if getattr(tel, name) is None else getattr(tel, name)[sl])
            for name in _SEGMENT_FIELDS
        }
        warnings = [*tel.warnings, text] if i == 0 else []
        out.append(
            dataclasses.replace(
                tel,
                **arrays,
                rows={k: v[sl] for k, v in tel.rows.items()},
                warnings=warnings,
                breaks=np.zeros(0, dtype=np.int64),
            )
        )
    return out


def join_streams(parts: list[Streams]) -> Streams:
    """The streams of several segments as one, for one MCAP: every stream concatenated in time,
    and in ``metadata["segments"]`` each segment's sample counts and own metadata, from which
    :func:`split_streams` gives the segments back. One segment is returned as it is."""
    if len(parts) == 1:
        return parts[0]

    def cat(name: str):
        first = getattr(parts[0], name)
        return type(first)(
            **{
                f.name: np.concatenate([getattr(getattr(p, name), f.name) for p in parts])
                for f in dataclasses.fields(first)
            }
        )

    telemetry = {k: np.concatenate([p.telemetry[k] for p in parts]) for k in parts[0].telemetry}
    listing = [
        {
            "counts": {
                "imu": len(p.imu),
                "truth": len(p.truth),
                "gnss": len(p.gnss.t),
                "baro": len(p.baro.t),
                "telemetry": len(next(iter(p.telemetry.values()), ())),
            },
            "metadata": p.metadata,
        }
        for p in parts
    ]
    metadata = dict(parts[0].metadata) | {"segments": {"count": len(parts), "parts": listing}}
    return Streams(
        imu=cat("imu"),
        truth=cat("truth"),
        gnss=cat("gnss"),
        baro=cat("baro"),
        telemetry=telemetry,
        metadata=metadata,
    )


def _cut(stream, sl: slice):
    """A stream dataclass with every array sliced (a stored stream, :mod:`ingest.mcap_blocks`,
    cuts itself)."""
    if hasattr(stream, "cut"):
        return stream.cut(sl)
    return type(stream)(**{f.name: getattr(stream, f.name)[sl] for f in dataclasses.fields(stream)})


def part_metadata(metadata: dict) -> list[dict]:
    """The metadata of each segment of an MCAP's ``metadata``, as :func:`split_streams` gives
    the segments (one part for a record that was not split)."""
    listing = metadata.get("segments", {}).get("parts")
    return [part["metadata"] for part in listing] if listing else [metadata]


def split_streams(streams: Streams) -> list[Streams]:
    """The segments of streams joined by :func:`join_streams` (read back from one MCAP), in
    time order; streams of a single segment as a list of one."""
    listing = streams.metadata.get("segments", {}).get("parts")
    if not listing:
        return [streams]
    out = []
    start = dict.fromkeys(("imu", "truth", "gnss", "baro", "telemetry"), 0)
    for part in listing:
        sl = {k: slice(start[k], start[k] + n) for k, n in part["counts"].items()}
        for k, n in part["counts"].items():
            start[k] += n

        out.append(
            Streams(
                imu=_cut(streams.imu, sl["imu"]),
                truth=_cut(streams.truth, sl["truth"]),
                gnss=_cut(streams.gnss, sl["gnss"]),
                baro=_cut(streams.baro, sl["baro"]),
                telemetry={k: v[sl["telemetry"]] for k, v in streams.telemetry.items()},
                metadata=part["metadata"],
            )
        )
    return out


# ----------------------------------------------------------------------------------------------
# results


def _cat(values: list[object]) -> object:
    """Join per-segment values along time: arrays are concatenated, dataclasses and dicts
    field by field; anything else (layouts, names, flags) is the same in every segment."""
    first = values[0]
    if isinstance(first, np.ndarray):
        return np.concatenate(values, axis=0)
    if dataclasses.is_dataclass(first) and not isinstance(first, type):
        return dataclasses.replace(
            first,
            **{
                f.name: _cat([getattr(v, f.name) for v in values])
                for f in dataclasses.fields(first)
                if f.init
            },
        )
    if isinstance(first, dict) and all(isinstance(v, dict) for v in values):
        common = [k for k in first if all(k in v for v in values)]
        return {k: _cat([v[k] for v in values]) for k in common}
    return first


def concat_results(results: list[RunResult], starts: list[str] | None = None) -> RunResult:
    """One result over several segments, in time order, for one recording and one summary.

    Parameters
    ----------
    results : list of RunResult
        One per segment, each from its own filter start, in time order.
    starts : list of str, optional
        How each segment's filter started ("alignment" or "airborne"), for the properties.

    Returns
    -------
    RunResult
        Series concatenated (the breaks show as jumps in ``t``); events of all segments plus a
        ``segment_start`` event at each segment's first step; ``properties`` of the first
        segment with ``segments`` (one entry per segment: the times of its first and last
        filter step, how it started, its alignment) added;
        timings summed. Outage windows are the same for every segment and kept once.
    """
    if len(results) == 1:
        return results[0]
    head = results[0]
    joined = {
        f.name: _cat([getattr(r, f.name) for r in results])
        for f in dataclasses.fields(RunResult)
        if f.name not in ("events", "properties", "timings", "outages")
    }
    events: list[Event] = []
    for i, r in enumerate(results):
        if len(r.t):
            text = f"segment {i + 1} of {len(results)}: the filter starts again"
            events.append(Event(float(r.t[0]), "segment_start", text))
        events.extend(r.events)
    events.sort(key=lambda e: e.t)
    timings: dict[str, float] = {}
    for r in results:
        for k, v in r.timings.items():
            timings[k] = timings.get(k, 0.0) + float(v)
    properties = dict(head.properties)
    properties["segments"] = [
        {
            "index": i + 1,
            "first_step_s": float(r.t[0]) if len(r.t) else float("nan"),
            "last_step_s": float(r.t[-1]) if len(r.t) else float("nan"),
            "start": starts[i] if starts else None,
            "alignment": r.properties.get("alignment", {}),
        }
        for i, r in enumerate(results)
    ]
    return RunResult(
        **joined,
        events=events,
        properties=properties,
        timings=timings,
        outages=list(head.outages),
    )


def started_at_rest(result: RunResult) -> bool:
    """Whether the filter of ``result`` started with a stationary alignment."""
    return bool(result.properties.get("alignment", {}).get("alignment_s"))


def airborne_start_warning(profile: Profile, t0: float, label: str = "") -> str:
    """The warning for a filter that starts without alignment.

    Parameters
    ----------
    profile : the filter's sensor profile (its ``[initial]`` section is the P0 used)
    t0 : the segment's start, s
    label : prefix, e.g. "segment 2 of 3: "
    """
    deg = np.degrees
    return (
        f"{label}the record does not start at rest at {t0:.0f} s, so there is no stationary "
        "alignment: the filter starts from the first sample with the wide initial uncertainty "
        f"of profile '{profile.name}' (section initial: position {profile.initial_position:g} m, "
        f"velocity {profile.initial_velocity:g} m/s, tilt {deg(profile.initial_tilt):g} deg, "
        f"heading {deg(profile.initial_heading):g} deg, 1 sigma) and converges as the aircraft "
        "manoeuvres; expect larger errors over the first minutes."
    )
