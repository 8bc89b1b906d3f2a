"""Physical plausibility checks of the telemetry values read, with their thresholds.

:func:`ingest.telemetry.read_telemetry` calls them on the values in the project's units, once the
table (:mod:`ingest.telemetry_csv`) is read. Each threshold separates plausible flight data from
a unit or a column that is wrong, with a wide margin, so that the checks fire on mistakes and not
on unusual flights; other readers use the same limits (:mod:`ingest.rawlog`,
:mod:`ingest.log_streams`, :mod:`ingest.reconstruction`).

Validation
----------
Errors (:class:`foundation.errors.InputError`, one paragraph naming the file, the line or column,
what is wrong and how to fix it): latitude outside [-90, 90], longitude outside [-180, 360),
pitch outside [-90, 90] (checked in :func:`ingest.telemetry.read_telemetry` with
``ANGLE_EPS``), degrees that look like radians (positions, heading), height outside
[-1 km, 100 km], speed above 2000 m/s, specific force above 20 g or a median vertical specific
force outside [0.5 g, 2 g], angular rate above 10 rad/s, positions and velocity that disagree by
more than a factor 20 with a sample step outside [0.01, 60] s (the time in another unit).

Warnings (in :attr:`ingest.telemetry.Telemetry.warnings`): the positions are compared with the
velocity, and the height with the vertical velocity: a disagreement by more than a factor 1.5
(a unit wrong somewhere) is a warning.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from foundation.units import STANDARD_GRAVITY
from fusion import earth
from fusion.rotation import wrap_pi
from ingest.column_map import SPECIFIC_FORCE
from ingest.telemetry_csv import (
    GAP_FACTOR,
    GAP_MAX_S,
    NAN_DROP_FRACTION,
    _fmt,
    _lines_text,
    _Reader,
)

# Validation thresholds. Each one separates "plausible flight data" from "a unit or a column is
# wrong" with a wide margin, so that they fire on mistakes and not on unusual flights.
MAX_HEIGHT_M = 100e3  # m; the Karman line: no aircraft flies there
MIN_HEIGHT_M = -1e3  # m; below the Dead Sea (-430 m) plus the geoid's deepest dip (-106 m)
MAX_SPEED_MPS = 2000.0  # m/s; about Mach 6, beyond any aircraft
MAX_SPECIFIC_FORCE = 20.0 * STANDARD_GRAVITY  # m/s^2; twice a fighter's structural limit
UP_FORCE_RANGE = (0.5 * STANDARD_GRAVITY, 2.0 * STANDARD_GRAVITY)  # median f_y of a flight
G_READ_AS_MPS2 = (0.5, 2.0)  # m/s^2: a median |f| here is about 1 g quoted in g, read as m/s^2
MAX_RATE_RPS = 10.0  # rad/s; 570 deg/s, beyond the roll rate of aerobatic aircraft
ANGLE_EPS = 1e-9  # rad; slack on range limits for the rounding of the deg -> rad factor
MOVING_SPEED_MPS = 30.0  # m/s; above taxi speed the position noise is small against a step
MIN_MOVING_STEPS = 10  # moving steps needed before positions are compared with velocity
MIN_PATH_M = 5e3  # m; distance flown needed before positions are compared with velocity
RATIO_TOLERANCE = 1.5  # positions vs velocity: wind or crab never explain more than this
UNIT_RATIO_REFUSED = 20.0  # ... beyond this factor, with a sample step outside the next line's
TELEMETRY_STEP_S = (0.01, 60.0)  # range, the time is in another unit (ms read as s: 1000)
RADIAN_PATH_RATIO = 0.1  # path / integral of speed below this: positions are radians (1/57)
MIN_CLIMB_M = 300.0  # m of integrated vertical speed before height is compared with it
HEADING_AGREES = math.radians(30.0)  # heading vs track: crab and magnetic variation stay inside
HEADING_DISAGREES = math.radians(45.0)  # ... and a heading read in the wrong unit lands outside
LONG_RECORD_S = 600.0  # s; without track information "radian" headings need this long a record
MIN_TURN_RAD = 1.0  # rad; span of the heading values that counts as turning in that case


def _converted(units: str, si: str) -> str:
    """Say where a value quoted in SI came from, e.g. " (converted from kt)"; "" if SI."""
    return "" if units == si else f" (converted from {units})"


def _unit_or_rows(bad: NDArray, lines: NDArray, unit_fix: str) -> str:
    """The fix for impossible values: a wrong unit when many rows have them, else bad rows."""
    if bad.sum() > NAN_DROP_FRACTION * bad.size:
        return unit_fix
    which = _lines_text(lines[bad])
    return (
        f"Only {which} {'has' if bad.sum() == 1 else 'have'} such values, so they look corrupt "
        "rather than in a wrong unit: correct or delete those rows."
    )


def _steps(t: NDArray, lat: NDArray, lon: NDArray, h: NDArray):
    """North and east displacement of each step (m, local flat-Earth) and its duration (s)."""
    m, n = earth.principal_radii(lat[:-1])
    d_n = np.diff(lat) * (m + h[:-1])
    d_e = wrap_pi(np.diff(lon)) * (n + h[:-1]) * np.cos(lat[:-1])
    return d_n, d_e, np.diff(t)


def _bridged(dt: NDArray) -> NDArray:
    """The steps that are not segment breaks (see :meth:`_Reader.check_time`)."""
    if not dt.size:
        return np.ones(0, bool)
    return ~((dt > GAP_FACTOR * float(np.median(dt))) & (dt > GAP_MAX_S))


def _path_ratio(t, lat, lon, h, v_n) -> tuple[float, float] | None:
    """Distance between the positions / distance the velocity accounts for, over the moving
    steps, and that distance (m); None when the record moves too little to tell.

    Sums, not per-step ratios: ADS-B positions are often repeated and then jump, which sums
    forgive."""
    d_n, d_e, dt = _steps(t, lat, lon, h)
    speed = np.hypot(v_n[:, 0], v_n[:, 2])
    mean = 0.5 * (speed[:-1] + speed[1:])
    # a step across a gap too long to bridge (a segment break) says nothing about the units
    moving = (mean > MOVING_SPEED_MPS) & _bridged(dt)
    flown = float(np.sum(mean[moving] * dt[moving]))
    if moving.sum() < MIN_MOVING_STEPS or flown < MIN_PATH_M:
        return None
    return float(np.sum(np.hypot(d_n, d_e)[moving])) / flown, flown


def _track(t, lat, lon, h, v_n) -> tuple[NDArray, NDArray]:
    """Track over ground (rad) and the sample it belongs to, where the aircraft moves."""
    if v_n is not None:
        speed = np.hypot(v_n[:, 0], v_n[:, 2])
        idx = np.flatnonzero(speed > MOVING_SPEED_MPS)
        return np.arctan2(v_n[idx, 2], v_n[idx, 0]), idx
    d_n, d_e, dt = _steps(t, lat, lon, h)
    idx = np.flatnonzero(np.hypot(d_n, d_e) > MOVING_SPEED_MPS * dt)
    return np.arctan2(d_e[idx], d_n[idx]), idx


def _median_angle_diff(a: NDArray, b: NDArray) -> float:
    return float(np.median(np.abs(wrap_pi(a - b))))


def _check_position(r: _Reader, lat, lon, h, lines: NDArray, raw) -> None:
    """Latitude, longitude and height within the ranges an aircraft can be in."""
    r.refuse_outside(
        "lat_deg",
        np.abs(lat) > np.pi / 2 + ANGLE_EPS,
        lines,
        raw("lat_deg"),
        "latitude",
        "[-90, 90] deg",
        "Check that the latitude and longitude columns are not swapped and that their "
        "unit is right ([units] lat_deg in the column map).",
    )
    r.refuse_outside(
        "lon_deg",
        (lon < -np.pi - ANGLE_EPS) | (lon >= 2.0 * np.pi - ANGLE_EPS),
        lines,
        raw("lon_deg"),
        "longitude",
        "[-180, 360) deg",
        "Check the longitude column and its unit ([units] lon_deg in the column map).",
    )
    bad = (h > MAX_HEIGHT_M) | (h < MIN_HEIGHT_M)
    if bad.any():
        k, val, more, where = r.first_bad("alt_m", bad, lines, raw("alt_m"))
        conv = f" ({_fmt(h[k])} m)" if r.cmap.unit("alt_m") != "m" else ""
        raise r.error(
            f"the height {val}{conv} is outside the "
            f"[{MIN_HEIGHT_M / 1e3:g}, {MAX_HEIGHT_M / 1e3:g}] km any aircraft flies in{more}.",
            _unit_or_rows(
                bad,
                lines,
                "The unit of the height column is probably wrong: declare it in the column "
                'map\'s [units] (alt_m = "m" or "ft").',
            ),
            where=where,
        )


def _check_units_against_positions(r: _Reader, t, lat, lon, h, v_n, raw) -> None:
    """Degrees that are radians; positions, height and velocity that disagree by a unit."""
    cmap = r.cmap
    # Only the columns whose degrees are implied by their canonical name are suspects; a unit
    # the map declares is trusted (that is how a real flight near 0 N 0 E is confirmed).
    suspects = [c for c in ("lat_deg", "lon_deg") if c not in cmap.units]
    ratio = _path_ratio(t, lat, lon, h, v_n) if v_n is not None else None
    if suspects and all(np.all(np.abs(raw(c)) <= np.pi) for c in suspects):
        # Read as degrees these all lie in a patch of the Gulf of Guinea. Decisive on top: the
        # other coordinate declared in radians, or positions that move 57 times too little.
        partner = {"lat_deg": "lon_deg", "lon_deg": "lat_deg"}
        other_rad = len(suspects) == 1 and cmap.unit(partner[suspects[0]]) == "rad"
        if other_rad or ratio is None or ratio[0] < RADIAN_PATH_RATIO:
            if other_rad:
                why = " while the other coordinate is declared in radians"
            elif ratio is not None:
                why = (
                    f" and the positions move only {ratio[0]:.3f} times as far as the velocity says"
                )
            else:
                why = ""
            ranges = " and ".join(
                f"{'latitude' if c == 'lat_deg' else 'longitude'} "
                f"({_fmt(raw(c).min())} to {_fmt(raw(c).max())})"
                for c in suspects
            )
            declare = " and ".join(f'{c} = "rad"' for c in suspects)
            confirm = " and ".join(f'{c} = "deg"' for c in suspects)
            raise r.error(
                f"every {ranges} lies within +-pi{why}: these look like radians, not the "
                "degrees they are read as.",
                f"If they are radians, declare [units] {declare} in a column map (--columns "
                f"MAP.toml); if they really are degrees near 0 N 0 E, declare [units] {confirm} "
                "there to confirm it.",
                where=" and ".join(r.col(c) for c in suspects),
            )
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    if (
        ratio is not None
        and not 1.0 / UNIT_RATIO_REFUSED <= ratio[0] <= UNIT_RATIO_REFUSED
        and not TELEMETRY_STEP_S[0] <= step <= TELEMETRY_STEP_S[1]
    ):
        # Not a warning: a replay of a record in ms read as s would last 1000 times as long
        # (an 83 h replay of 5 min, 4 GB of MCAP), and no recorder samples every 1000 s.
        raise r.error(
            f"the samples are {step:.3g} s apart and the positions move {ratio[0]:.3g} times "
            "as far as the velocity says: the time is in another unit than it is read in "
            "(1000 or 0.001 means ms vs s).",
            'Declare the unit of the time column in [units] of a column map, e.g. time_s = "ms" '
            "(--columns MAP.toml).",
            where=r.col("time_s"),
        )
    if ratio is not None and not 1.0 / RATIO_TOLERANCE <= ratio[0] <= RATIO_TOLERANCE:
        r.warn(
            f"the positions move {ratio[0]:.3g} times as far as the velocity says (over "
            f"{ratio[1] / 1e3:.0f} km flown faster than {MOVING_SPEED_MPS:g} m/s): a unit is "
            "probably wrong (1.94 or 0.51 means kt vs m/s, 1000 or 0.001 s vs ms): check "
            "[units] of the time, position and velocity columns."
        )
    if v_n is not None:
        dt = np.diff(t)
        vdt = np.where(_bridged(dt), 0.5 * (v_n[:-1, 1] + v_n[1:, 1]) * dt, 0.0)
        if np.sum(np.abs(vdt)) >= MIN_CLIMB_M:
            # Least squares through the origin: height noise does not bias it, unlike a ratio.
            slope = float(np.sum(np.diff(h) * vdt) / np.sum(vdt * vdt))
            if not 1.0 / RATIO_TOLERANCE <= slope <= RATIO_TOLERANCE:
                r.warn(
                    f"the height changes {slope:.3g} times as much as the vertical velocity "
                    "says: a unit is probably wrong (3.28 or 0.305 means ft vs m, 197 or "
                    "0.0051 ft/min vs m/s): check [units] of alt_m and the vertical velocity."
                )


def _check_heading_unit(r: _Reader, t, lat, lon, h, v_n, psi_raw: NDArray) -> None:
    """A heading read as degrees whose values all fit within a turn's worth of radians."""
    if "heading_deg" in r.cmap.units or r.cmap.unit("heading_deg") != "deg":
        return
    if not np.all((psi_raw >= -np.pi) & (psi_raw <= 2.0 * np.pi)):
        return
    track, idx = _track(t, lat, lon, h, v_n)
    if idx.size >= MIN_MOVING_STEPS:
        as_deg = _median_angle_diff(np.radians(psi_raw[idx]), track)
        as_rad = _median_angle_diff(psi_raw[idx], track)
        radians = as_rad < HEADING_AGREES and as_deg > HEADING_DISAGREES
        why = (
            f"; read as radians they follow the track over ground (median difference "
            f"{math.degrees(as_rad):.0f} deg against {math.degrees(as_deg):.0f} deg as degrees)"
        )
    else:
        span = float(np.ptp(psi_raw))
        radians = t[-1] >= LONG_RECORD_S and span > MIN_TURN_RAD
        why = (
            f" over {t[-1]:.0f} s, spanning {span:.3g} (a turn of "
            f"{math.degrees(span):.0f} deg if radians, {span:.3g} deg if degrees)"
        )
    if radians:
        raise r.error(
            f"every heading lies between {_fmt(psi_raw.min())} and {_fmt(psi_raw.max())}"
            f"{why}: these look like radians, not the degrees they are read as.",
            'Declare [units] heading_deg = "rad" (and pitch_deg, roll_deg if they are radians '
            "too) in a column map (--columns MAP.toml); if they really are degrees, declare "
            '[units] heading_deg = "deg" there to confirm it.',
            where=r.col("heading_deg"),
        )


def _check_magnitude(
    r, norm: NDArray, limit: float, lines: NDArray, what: str, unit: str, units: str,
    beyond: str, hint: str, where: str,
) -> None:  # fmt: skip
    """Refuse rows whose ``what`` (``norm``, SI ``unit``) is beyond what an aircraft does
    (``limit``): most often a wrong unit (``units``, as declared); ``where`` names the columns."""
    bad = norm > limit
    if not bad.any():
        return
    k = int(np.flatnonzero(bad)[0])
    raise r.error(
        f"the {what} is {_fmt(norm[k])} {unit}{_converted(units, unit)}, more than {beyond} "
        f"({limit:g} {unit})" + (f" ({int(bad.sum())} rows in all)." if bad.sum() > 1 else "."),
        _unit_or_rows(bad, lines, hint),
        where=f"line {lines[k]}, {where}",
    )


def _check_specific_force(r: _Reader, f_b: NDArray, lines: NDArray) -> None:
    g = STANDARD_GRAVITY
    mag = np.linalg.norm(f_b, axis=1)
    unit_set = {r.cmap.unit(c) for c in SPECIFIC_FORCE}
    units = ", ".join(sorted(unit_set))
    bad = mag > MAX_SPECIFIC_FORCE
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise r.error(
            f"the specific force is {_fmt(mag[k])} m/s^2{_converted(units, 'm/s^2')}, more "
            f"than {MAX_SPECIFIC_FORCE / g:g} g"
            + (f" ({int(bad.sum())} rows in all)." if bad.sum() > 1 else "."),
            _unit_or_rows(
                bad,
                lines,
                'The unit is probably wrong: declare [units] fx_mps2 = "g" or "m/s^2" (and '
                "fy_mps2, fz_mps2) in the column map.",
            ),
            where=f"line {lines[k]}, {r.col('fx_mps2')}",
        )
    med = np.median(f_b, axis=0)
    med_mag = float(np.median(mag))
    low, high = UP_FORCE_RANGE
    if low <= med[1] <= high:
        return
    if G_READ_AS_MPS2[0] <= med_mag <= G_READ_AS_MPS2[1] and "g" not in unit_set:
        hint = 'it looks like units of g: declare [units] fx_mps2 = "g" (and fy_mps2, fz_mps2).'
    elif low <= med_mag <= high:
        axis = int(np.argmax(np.abs(med)))
        hint = (
            f"gravity shows on body axis {'XYZ'[axis]} with sign {'+-'[int(med[axis] < 0)]}, "
            "so the axes are not ours (X forward, Y up, Z right): for forward-right-down "
            'columns declare [frame] body = "frd"; for a channel of opposite sign (a load '
            "factor, +1 g at rest, is up-positive) use [scale] ... = -1.0."
        )
    elif med_mag < low:
        hint = (
            "gravity seems to be removed (an acceleration rather than a specific force) or the "
            "unit is wrong; the reader needs what accelerometers measure."
        )
    else:
        hint = "the unit is probably wrong (m/s^2 or g)."
    raise r.error(
        f"the median specific force on the up axis Y is {_fmt(med[1])} m/s^2 (median magnitude "
        f"{_fmt(med_mag)} m/s^2), where flight gives about +{g:.2f} m/s^2.",
        f"Check the specific-force columns: {hint}",
        where=", ".join(r.col(c) for c in SPECIFIC_FORCE),
    )
