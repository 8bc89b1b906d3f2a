"""Every series of a run's ``.rrd`` as one table in SI units: ``replay export RUN.rrd -o X``.

One row per time of the recording's ``flight_time`` (the filter steps, plus any event time
between them), first column ``flight_time_s``; one column per series, named by what it is and
its SI unit, so a notebook needs neither Rerun nor the display units of the viewer:

=====================================  ==========================================================
column                                 from the recording
=====================================  ==========================================================
``truth/<q>_<u>``, ``estimate/...``,   ``nav/<q>/{truth,estimate,gnss}``: latitude, longitude,
``gnss/...``                           heading, pitch, roll in rad; height m; velocities m/s
                                       (``gnss`` only at the fixes used, empty elsewhere)
``nav_error/<axis>_<u>``               ``nav_error/<q>/error``: north, east, up (m), v_north ...
                                       (m/s), heading, pitch, roll (rad), radial (m)
``nav_sigma/<axis>_<u>``               the filter's 1 sigma of the same (the recorded 3 sigma / 3)
``filter/<kind>/<block>/<c>_<u>``      ``filter/{estimate,truth,error,sigma}/<block>``: every
                                       state in its SI unit (rad/s, m/s^2, ratio for scale
                                       factors, rad); position states as metres east, north, up
``innovation/<m>_<u>``,                ``filter/innovation/<m>``: innovation and its 1 sigma, at
``innovation_sigma/<m>_<u>``           the steps with a measurement
``filter/nis``, ``filter/nees``        normalised innovation squared, navigation NEES
``observability/mu_log10``,            ``observability/mu``, ``observability/mu_i/<block>``
``observability/mu_i/<block>/<c>_log10``
``event``, ``event_level``             ``events`` (several at one time joined by ``"; "``)
``phase/flight``, ``phase/gnss``       the state lanes, carried forward to every row
``smoother/<column>``                  the smoother's series, if recorded, named as the filter's
=====================================  ==========================================================

Left out: the ``-3sigma`` lines (the negated ``+3sigma``), the constant chi-square bounds, the
covariance and correlation tensors (``recordings.reader.load_tensor``), the map and attitude
scene. Values are converted from the recorded display units by the factors of
:data:`fusion.states.BLOCKS`, in float64.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from foundation.atomic import atomic_output, refuse_existing, refuse_input_as_output
from foundation.errors import InputError
from fusion.states import BLOCKS
from recordings import (
    ERROR,
    FILTER,
    FILTER_KINDS,
    INNOVATION,
    MINUS_3SIGMA,
    MU,
    MU_I,
    NAV,
    NAV_ERROR,
    NAV_QUANTITIES,
    NIS,
    NIS_BOUNDS,
    PHASE_FLIGHT,
    PHASE_GNSS,
    PLUS_3SIGMA,
    SIGMA_BAND,
)
from recordings.reader import Recording
from recordings.report import open_run
from recordings.rrd import NEES, NEES_BOUNDS

TIME_COLUMN = "flight_time_s"
SMOOTHER = "smoother"
FORMATS = {".parquet": "parquet", ".pq": "parquet", ".csv": "csv"}
#: an SI unit as a column-name suffix
SUFFIX = {"m": "m", "m/s": "mps", "rad": "rad", "rad/s": "radps", "m/s^2": "mps2", "1": "ratio"}
#: a recorded (display) unit: its SI unit and the factor display -> SI
RECORDED_UNITS = {
    "m": ("m", 1.0),
    "m/s": ("m/s", 1.0),
    "deg": ("rad", math.pi / 180.0),
    "arcmin": ("rad", 1.0 / BLOCKS["attitude"].display_scale),
}
#: nav_error columns of the position errors, by axis (the recording names them by quantity)
ERROR_AXES = {"latitude": "north", "longitude": "east", "height": "up"}
#: the position block's components (d lambda, d phi, dh) as the recording shows them, metres
POSITION_AXES = {"lon": "east", "lat": "north", "h": "up"}
#: a measurement's unit by its first path segment
MEASUREMENT_UNITS = {"position": "m", "velocity": "m/s"}
#: column groups in the order of the table (a column goes to the first prefix it starts with)
COLUMN_ORDER = (
    "truth/",
    "estimate/",
    "gnss/",
    "nav_error/",
    "nav_sigma/",
    "filter/estimate/",
    "filter/truth/",
    "filter/error/",
    "filter/sigma/",
    "innovation/",
    "innovation_sigma/",
    "filter/",
    "observability/",
    f"{SMOOTHER}/",
)
DROPPED = {NIS_BOUNDS, NEES_BOUNDS, f"{SMOOTHER}/radial_vs_filter"}  # constants, duplicates


class Column(NamedTuple):
    """How one recorded column is exported: its new name and the factor to SI."""

    name: str
    factor: float = 1.0


def _si(unit: str) -> tuple[str, float]:
    """(suffix, factor) for a recorded unit."""
    si, factor = RECORDED_UNITS[unit]
    return SUFFIX[si], factor


def _nav_column(parts: list[str]) -> Column | None:
    """``nav/<q>/<source>`` (or the smoother's ``nav/<q>``, its estimate)."""
    units = {q.name: q.unit for q in NAV_QUANTITIES}
    q, source = parts[1], parts[2] if len(parts) > 2 else "estimate"
    if q not in units:
        return None
    suffix, factor = _si(units[q])
    return Column(f"{source}/{q}_{suffix}", factor)


def _nav_error_column(parts: list[str]) -> Column | None:
    """``nav_error/<q>/<error|+3sigma|-3sigma>`` as an error or a 1 sigma by axis."""
    units = {q.name: q.error_unit for q in NAV_QUANTITIES} | {"radial": "m"}
    q, series = parts[1], parts[2] if len(parts) > 2 else ERROR
    if q not in units or series == MINUS_3SIGMA:
        return None
    suffix, factor = _si(units[q])
    axis = ERROR_AXES.get(q, q)
    if series == PLUS_3SIGMA:
        return Column(f"nav_sigma/{axis}_{suffix}", factor / SIGMA_BAND)
    return Column(f"nav_error/{axis}_{suffix}", factor)


def _state_column(parts: list[str], kind: str) -> Column | None:
    """``<kind>/<block>/<component>`` in the state's SI unit (position as metres)."""
    block, component = parts[-2], parts[-1]
    if block not in BLOCKS or component not in BLOCKS[block].components:
        return None
    if block == "position":  # shown as metres east, north, up
        return Column(f"{kind}/{block}/{POSITION_AXES[component]}_m")
    b = BLOCKS[block]
    return Column(f"{kind}/{block}/{component}_{SUFFIX[b.unit]}", 1.0 / b.display_scale)


def _innovation_column(column: str) -> Column | None:
    """``filter/innovation/<m>/<error|+3sigma|-3sigma>`` as an innovation or its 1 sigma."""
    name, series = column[len(INNOVATION) + 1 :].rsplit("/", 1)
    unit = MEASUREMENT_UNITS[name.split("/")[0]]  # KeyError: a measurement without a unit
    if series == MINUS_3SIGMA:
        return None
    suffix = SUFFIX[unit]
    if series == PLUS_3SIGMA:
        return Column(f"innovation_sigma/{name}_{suffix}", 1.0 / SIGMA_BAND)
    return Column(f"innovation/{name}_{suffix}")


def column_for(recorded: str) -> Column | None:
    """How the recorded column ``recorded`` is exported, None when it is left out.

    Raises
    ------
    KeyError
        For a series this module does not know (a newer writer): it would have no unit.
    """
    prefix, column = "", recorded
    if column.startswith(f"{SMOOTHER}/"):
        prefix, column = f"{SMOOTHER}/", column[len(SMOOTHER) + 1 :]
    if any(recorded == d or recorded.startswith(f"{d}/") for d in DROPPED):
        return None
    parts = column.split("/")
    out: Column | None
    if column in (NIS, NEES):
        out = Column(column.rsplit("/", 1)[0])
    elif column == MU:
        out = Column(f"{MU}_log10")
    elif column.startswith(f"{MU_I}/"):
        out = Column(f"{column}_log10")
    elif column.startswith(f"{INNOVATION}/"):
        out = _innovation_column(column)
    elif parts[0] == NAV:
        out = _nav_column(parts)
    elif parts[0] == NAV_ERROR:
        out = _nav_error_column(parts)
    elif parts[0] == FILTER and parts[1] in FILTER_KINDS:
        out = _state_column(parts, f"{FILTER}/{parts[1]}")
    elif prefix and parts[0] in FILTER_KINDS:  # smoother/<kind>/<block>, named as the filter's
        out = _state_column(parts, f"{FILTER}/{parts[0]}")
    else:
        raise KeyError(recorded)
    if out is None:
        return None
    return Column(prefix + out.name, out.factor)


def _group(name: str) -> int:
    """The rank of a column's group in :data:`COLUMN_ORDER`."""
    return next((i for i, p in enumerate(COLUMN_ORDER) if name.startswith(p)), len(COLUMN_ORDER))


def series_table(rec: Recording) -> pd.DataFrame:
    """Every exported series of ``rec`` (see the module docstring), index ``flight_time_s``."""
    frame = rec.load("**")
    keep, names, factors = [], [], []
    for recorded in frame.columns:
        try:
            col = column_for(recorded)
        except KeyError:
            raise InputError(
                f"the recording holds a series this export does not know ({recorded}).",
                "Export it with the replay that wrote it, or read it with recordings.reader.",
                path=rec.path,
            ) from None
        if col is not None:
            keep.append(recorded)
            names.append(col.name)
            factors.append(col.factor)
    values = frame[keep].to_numpy() * np.asarray(factors)
    table = pd.DataFrame(values, index=frame.index, columns=names)
    table = table[sorted(names, key=_group)]
    events = rec.events()
    if len(events):
        joined = events.groupby(level=0, sort=True).agg("; ".join)
        joined.columns = ["event", "event_level"]
        table = table.join(joined, how="outer")
    for lane in (PHASE_FLIGHT, PHASE_GNSS):
        states = rec.states(lane)
        states = states[~states.index.duplicated(keep="last")]
        table[lane] = states.reindex(table.index.union(states.index)).ffill().reindex(table.index)
    table.index.name = TIME_COLUMN
    return table


def write(source: str | Path, output: str | Path, force: bool = False) -> pd.DataFrame:
    """Export the recording ``source`` to ``output`` (``.parquet`` or ``.csv``), all or nothing.

    Parameters
    ----------
    source : the ``.rrd`` of a ``replay run``
    output : the table to write; its suffix picks the format
    force : overwrite an existing ``output``

    Returns
    -------
    pandas.DataFrame
        The table written (index ``flight_time_s``).
    """
    output = Path(output)
    refuse_input_as_output(source, output)
    fmt = FORMATS.get(output.suffix.lower())
    if fmt is None:
        raise InputError(
            f"cannot tell the table format from the suffix {output.suffix!r}.",
            f"Name the output with one of {', '.join(FORMATS)}.",
            path=output,
        )
    refuse_existing(output, force)
    rec, _ = open_run(source)
    table = series_table(rec)
    with atomic_output(output, force=force) as tmp:
        if fmt == "parquet":
            table.to_parquet(tmp, engine="pyarrow")
        else:
            table.to_csv(tmp)
    return table
