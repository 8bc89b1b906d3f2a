"""The run summary rebuilt from a ``.rrd`` alone (no RunResult, no input files).

:func:`read_inputs` reads back the series :func:`fusion.summary.figures` is computed from
(the navigation errors, the north and east position sigma, the navigation NEES, the outages,
the alignment and the last instrument values), so ``replay report`` computes its figures with
the very function ``replay run`` used, on the very same float64 values, and prints them with
the same :func:`summary_rows`. Nothing here decides which steps count (that is
:mod:`fusion.summary`); this module only knows where the recording keeps each series.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from foundation.errors import InputError
from fusion.summary import CONFIDENCE, Figures, InstrumentFinal, SummaryInputs, figures
from recordings import APPLICATION_ID, ERROR, FILTER, METADATA, RADIAL, filter_path, nav_error_path
from recordings.rrd import NEES

if TYPE_CHECKING:  # the reader brings pandas (0.3 s): `replay run` prints its tables without it
    import pandas as pd

    from recordings.reader import Recording

#: the nav_error entities of the N, H, E position errors, and of velocity and attitude
POSITION_NHE = ("latitude", "height", "longitude")
VELOCITY_NHE = ("v_north", "v_up", "v_east")
ATTITUDE_HPR = ("heading", "pitch", "roll")
#: the filter/sigma columns of the position error in metres north and east
SIGMA_NORTH, SIGMA_EAST = (f"{filter_path('sigma', 'position')}/{c}" for c in ("lat", "lon"))
FINAL_KINDS = ("truth", "estimate", "sigma")

INSTRUMENT_TITLE = "instrument errors at the end"
INSTRUMENT_COLUMNS = ["state", "unit", "truth", "estimate", "σ"]
RUN_TITLE = "run"
RUN_COLUMNS = ["", "value"]
PROVENANCE_TITLE = "recording"


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


def open_run(path: str | Path) -> tuple[Recording, dict]:
    """The recording at ``path`` and its metadata, or an :class:`InputError` saying why it is
    not the recording of a ``replay run``."""
    from recordings.reader import Recording

    rec = Recording(path)
    apps = sorted({s.application_id for s in rec.stores})
    fix = "Give the .rrd that `replay run` wrote (`replay run INPUT -o RUN.rrd` makes one)."
    if APPLICATION_ID not in apps:
        raise InputError(
            f"this is not the recording of a `replay run` (it was written by "
            f"{', '.join(repr(a) for a in apps) or 'an unknown application'}).",
            fix,
            path=path,
        )
    try:
        meta = rec.metadata()
    except KeyError:
        raise InputError(f"the recording has no {METADATA} document.", fix, path=path) from None
    missing = [e for e in (RADIAL, NEES, filter_path("sigma", "position")) if e not in rec.entities]
    if missing:
        raise InputError(
            f"the recording lacks {', '.join(missing)} (written by an older replay, format "
            f"version {meta.get('format_version', '?')}, or by another command).",
            "Record the run again with `replay run`.",
            path=path,
        )
    return rec, meta


def _column(frame: pd.DataFrame, name: str, path: Path) -> np.ndarray:
    if name not in frame:
        raise InputError(f"the recording has no series {name}.", "Record it again.", path=path)
    return frame[name].to_numpy()


def read_inputs(rec: Recording, meta: dict) -> SummaryInputs:
    """The :class:`~fusion.summary.SummaryInputs` of a recording opened by :func:`open_run`."""
    errors = rec.load(f"{nav_error_path('*')}/{ERROR}")
    sigma = rec.load(f"{filter_path('sigma', 'position')}/*")
    nees = rec.load(NEES)
    t = errors.index.to_numpy()
    for frame in (sigma, nees):
        if not np.array_equal(frame.index.to_numpy(), t):
            raise InputError(
                "its series are not on one set of filter steps.",
                "Record the run again with `replay run`.",
                path=rec.path,
            )

    def block(names: tuple[str, ...]) -> np.ndarray:
        columns = [_column(errors, f"{nav_error_path(q)}/{ERROR}", rec.path) for q in names]
        return np.stack(columns, axis=1)

    layout = meta["layout"]
    kinds = layout["kinds"]
    navigation = [b for b in layout["blocks"] if kinds[b] == "navigation"]
    return SummaryInputs(
        t=t,
        position_error=block(POSITION_NHE),
        velocity_error=block(VELOCITY_NHE),
        attitude_error=block(ATTITUDE_HPR),
        radial_error=_column(errors, f"{RADIAL}/{ERROR}", rec.path),
        sigma_north=_column(sigma, SIGMA_NORTH, rec.path),
        sigma_east=_column(sigma, SIGMA_EAST, rec.path),
        nees=_column(nees, NEES, rec.path),
        nees_dof=sum(1 for name in layout["names"] if name.split("/")[0] in navigation),
        outages=[(float(a), float(b)) for a, b in meta["outages"]],
        alignment=dict(meta.get("properties", {}).get("alignment", {})),
        instruments=read_instruments(rec, layout),
    )


def read_instruments(rec: Recording, layout: dict) -> list[InstrumentFinal]:
    """Each instrument state at the last filter step, as recorded (display units)."""
    # the last filter step, as the run takes it (a real log's instrument truth is all NaN)
    last = {kind: rec.load(f"{FILTER}/{kind}/**").iloc[-1] for kind in FINAL_KINDS}
    rows = []
    for name in layout["names"]:
        block = name.split("/")[0]
        if layout["kinds"][block] == "navigation":
            continue
        values = [float(last[k][f"{FILTER}/{k}/{name}"]) for k in FINAL_KINDS]
        rows.append(InstrumentFinal(name, layout["display_units"][block], *values))
    return rows


def read_figures(path: str | Path) -> tuple[Figures, dict]:
    """The figures of the run recorded at ``path`` and the recording's metadata."""
    rec, meta = open_run(path)
    return figures(read_inputs(rec, meta)), meta


# ---------------------------------------------------------------------------------------------
# Formatting (the run's tables, shared by `replay run` and `replay report`)
# ---------------------------------------------------------------------------------------------


#: what a figure that cannot be computed shows (a real log without the autopilot's estimate
#: has no truth to take errors against): never "nan"
NOT_AVAILABLE = "n/a"


def _num(x: float, spec: str) -> str:
    return format(x, spec) if math.isfinite(x) else NOT_AVAILABLE


def _triple(values: tuple[float, float, float], unit: str) -> str:
    return " ".join(_num(x, ".3f") for x in values) + f" {unit}"


def summary_rows(fig: Figures) -> tuple[list[list[str]], list[list[str]]]:
    """The rows of the instrument table and of the run table (figures only), as text.

    Returns
    -------
    instruments : rows ``[state, unit, truth, estimate, sigma]``, columns
        :data:`INSTRUMENT_COLUMNS`
    run : rows ``[figure, value]``, columns :data:`RUN_COLUMNS`
    """
    rows = []
    for o in fig.outages:
        rows.append(
            [
                f"outage {o.start_s:.0f}-{o.end_s:.0f} s: radial error at end",
                f"{_num(o.radial_end_m, '.1f')} m (1σ {_num(o.sigma_end_m, '.1f')} m)",
            ]
        )
        rows.append(["  max radial error within", f"{_num(o.radial_max_m, '.1f')} m"])
    rows.append(["RMS with GNSS: position N H E", _triple(fig.rms_position_m, "m")])
    rows.append(["RMS with GNSS: velocity N H E", _triple(fig.rms_velocity_mps, "m/s")])
    rows.append(["RMS with GNSS: heading pitch roll", _triple(fig.rms_attitude_arcmin, "arcmin")])
    rows.append(
        [
            f"navigation NEES: mean, inside {CONFIDENCE * 100:.0f} % band",
            f"{_num(fig.nees_mean, '.2f')}, {_num(fig.nees_in_band * 100, '.0f')} %",
        ]
    )
    if fig.alignment is not None:
        rows.append(
            [
                "alignment: heading error left",
                f"{_num(fig.alignment.heading_error_arcmin, '.2f')} arcmin (method's "
                f"eps_E/(W cos phi): {_num(fig.alignment.method_arcmin, '.2f')})",
            ]
        )
    inst = [
        [r.name, r.unit, _num(r.truth, "+.4g"), _num(r.estimate, "+.4g"), _num(r.sigma, ".3g")]
        for r in fig.instruments
    ]
    return inst, rows


def provenance(meta: dict) -> dict[str, object]:
    """Where the recorded run came from: input and digest, seed, filter, the tool's version."""
    props = meta.get("properties", {})
    source = props.get("input", {}) if isinstance(props.get("input"), dict) else {}
    filt = props.get("filter", {}) if isinstance(props.get("filter"), dict) else {}
    return {
        "input": source.get("file"),
        "sha256": source.get("sha256"),
        "seed": props.get("seed"),
        "filter": filt.get("variant"),
        "replay": meta.get("tool", {}).get("version"),
        "format_version": meta.get("format_version"),
    }


def provenance_rows(meta: dict) -> list[list[str]]:
    """Rows ``[name, value]`` of :func:`provenance`, ``?`` where unknown."""
    return [[k, "?" if v is None else str(v)] for k, v in provenance(meta).items()]


def as_json(fig: Figures, meta: dict) -> dict:
    """What ``replay report --json`` prints: ``figures`` (:meth:`Figures.as_dict`) and
    ``provenance``."""
    return {"figures": fig.as_dict(), "provenance": provenance(meta)}
