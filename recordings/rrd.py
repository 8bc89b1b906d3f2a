"""Write one :class:`fusion.result.RunResult` as a Rerun ``.rrd`` file (layout: :mod:`recordings`).

Everything that has one value per filter step goes through ``send_columns`` (one call per
entity, :mod:`recordings.series`), so a 3 h flight costs about a second; the covariance and
correlation tensors too, a chunk of steps at a time (:mod:`recordings.tensors`).
"""

from __future__ import annotations

import contextlib
import json
import uuid
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

import foundation
from foundation.atomic import atomic_output
from fusion import earth, summary
from fusion.result import FilterSeries, NavSeries, RunResult
from fusion.rotation import euler2mat
from fusion.states import BLOCKS, Layout
from recordings import (
    APPLICATION_ID,
    ATTITUDE,
    ATTITUDE_AXES,
    ATTITUDE_BODY,
    BAND,
    CORRELATION,
    COVARIANCE,
    ERROR,
    EVENTS,
    FILTER,
    FORMAT_VERSION,
    MAP,
    METADATA,
    MU,
    NAV_QUANTITIES,
    NIS,
    NIS_BOUNDS,
    PHASE_FLIGHT,
    PHASE_GNSS,
    PLUS_3SIGMA,
    RADIAL,
    SIGMA_BAND,
    filter_path,
    innovation_path,
    mu_i_path,
    nav_error_path,
    nav_path,
)
from recordings import blueprint as bp
from recordings.series import lines, send_rows, send_series, time_columns, utc_clock
from recordings.tensors import TENSOR_DTYPE, mat3x3_column, send_tensors

#: two-sided: the bounds are the 2.5 % and 97.5 % chi-square quantiles
NIS_CONFIDENCE = summary.CONFIDENCE
#: steps of a held covariance history logged at once (as many as the filter sends at a time)
HISTORY_CHUNK = 500
HEADING_PERIOD_DEG = 360.0
#: the navigation NEES per step and its chi-square bounds, recorded because ``replay report``
#: needs it exactly: from the float32 covariance it differs by up to 1e-5 per step (il96),
#: enough to move a step across the band
NEES = f"{FILTER}/nees/value"
NEES_BOUNDS = f"{FILTER}/nees/chi2_95"

FLIGHT_STATE_BEFORE = {"alignment_end": "alignment", "takeoff": "ground", "landing": "airborne"}
FLIGHT_STATE_AFTER = {"alignment_end": "ground", "takeoff": "airborne", "landing": "ground"}
UNKNOWN_STATE = "unknown"
GNSS_AVAILABLE, GNSS_OUTAGE = "available", "outage"
WARNING_EVENTS = {"outage_start"}

AIRCRAFT_HALF_SIZES = [[1.0, 0.12, 0.12], [0.25, 0.03, 1.0], [0.12, 0.3, 0.02]]
AIRCRAFT_CENTERS = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [-0.85, 0.3, 0.0]]  # fuselage, wing, fin
BODY_AXES = np.eye(3) * 1.5


# ---------------------------------------------------------------------------------------------
# Entry point
# ---------------------------------------------------------------------------------------------


def write(
    run: RunResult,
    path: str | Path,
    *,
    force: bool = True,
    recording_id: str | None = None,
    application_id: str = APPLICATION_ID,
) -> Path:
    """Record ``run`` to ``path`` with the default blueprint embedded; all or nothing.

    Parameters
    ----------
    run : RunResult
        The replay to record.
    path : str or Path
        The ``.rrd`` to write. It appears only once complete (see :mod:`foundation.atomic`).
    force : bool
        Overwrite an existing file.
    recording_id : str, optional
        Defaults to a UUID derived from ``run.properties``, so a re-run of the same input and
        configuration replaces the same recording in the viewer.
    application_id : str
        The Rerun application id.

    Returns
    -------
    Path
        ``path``.
    """
    layout, names = run.filt.layout, run.filt.measurement_names
    with open_recording(
        path,
        layout,
        names,
        run.properties,
        force=force,
        recording_id=recording_id,
        application_id=application_id,
    ) as recorder:
        recorder.run(run)
    return Path(path)


class Recorder:
    """An open recording of one run, filled while the run goes on: the covariance history
    chunk by chunk as the filter sends it (:meth:`covariance`, a
    :data:`fusion.filter.CovarianceSink`), everything else once the run is complete
    (:meth:`run`)."""

    def __init__(self, rec: rr.RecordingStream, layout: Layout) -> None:
        self.rec, self.layout, self._legend = rec, layout, True

    def covariance(self, t: NDArray, p: NDArray) -> None:
        """Log the posterior covariance ``p`` (C, n, n) of the steps at ``t`` (C,) s."""
        log_covariance(self.rec, t, p, self.layout if self._legend else None)
        self._legend = False

    def run(self, run: RunResult) -> None:
        """Log every part of ``run``; its covariance history too, if it holds one, in chunks of
        :data:`HISTORY_CHUNK` steps, so that its conversions never hold more."""
        cov = run.filt.covariance
        for a in range(0, len(cov), HISTORY_CHUNK):
            self.covariance(run.t[a : a + HISTORY_CHUNK], cov[a : a + HISTORY_CHUNK])
            self.rec.flush()  # to the file: else the stream buffers what is logged faster
        log_run(self.rec, run)


@contextlib.contextmanager
def open_recording(
    path: str | Path,
    layout: Layout,
    measurement_names: Sequence[str],
    properties: dict,
    *,
    force: bool = True,
    recording_id: str | None = None,
    application_id: str = APPLICATION_ID,
    blueprint: rrb.Blueprint | None = None,
) -> Iterator[Recorder]:
    """A :class:`Recorder` writing to a temporary file beside ``path``, renamed to ``path`` once
    the block ends without an error (else removed: all or nothing).

    ``properties`` are the run's as far as known when it opens (input, seed, configuration):
    they name the recording and fix its id (:func:`derived_recording_id`) and its UTC clock.
    ``blueprint`` defaults to :func:`recordings.blueprint.default_blueprint`.
    """
    blueprint = blueprint or bp.default_blueprint(layout, list(measurement_names))
    rec = new_stream(application_id, recording_id or derived_recording_id(properties))
    with atomic_output(path, force=force) as tmp, utc_clock(properties):
        try:
            rec.save(tmp, default_blueprint=blueprint)
            rec.send_recording_name(recording_name(properties))
            yield Recorder(rec, layout)
            # The footer (the file's manifest) is written when the sink closes.
            rec.flush()
        finally:
            rec.disconnect()


def recording_name(properties: dict) -> str:
    """What the viewer lists the recording as: the input and the filter variant."""
    source, filt = properties.get("input", {}), properties.get("filter")
    name = Path(source.get("file") or "run").name if isinstance(source, dict) else str(source)
    variant = filt.get("variant", "") if isinstance(filt, dict) else ""
    return f"{name}: {variant}" if variant else name


def new_stream(application_id: str, recording_id: str) -> rr.RecordingStream:
    """A recording stream with no wall-clock data in it, so that files compare by value."""
    rec = rr.RecordingStream(application_id, recording_id=recording_id, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def derived_recording_id(properties: dict) -> str:
    """A UUID fixed by a run's properties (input digest, seed, configuration)."""
    return str(uuid.uuid5(uuid.NAMESPACE_URL, to_json(properties, indent=None)))


def log_run(rec: rr.RecordingStream, run: RunResult) -> None:
    """Log every part of ``run`` into ``rec`` but its covariance history (:class:`Recorder`
    logs that, as it comes)."""
    log_metadata(rec, run)
    log_navigation(rec, run)
    log_navigation_errors(rec, run)
    log_filter_states(rec, run)
    log_innovations(rec, run.t, run.filt)
    log_nees(rec, run)
    log_observability(rec, run.t, run.filt)
    log_events(rec, run)
    log_phases(rec, run)
    log_map(rec, run)
    log_attitude(rec, run)


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def to_json(value: object, indent: int | None = 2) -> str:
    """JSON for properties that may hold numpy values, paths or dataclasses."""

    def default(obj: object) -> object:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        if hasattr(obj, "__dataclass_fields__"):
            return {k: getattr(obj, k) for k in obj.__dataclass_fields__}
        return str(obj)

    return json.dumps(value, default=default, indent=indent, sort_keys=True)


# ---------------------------------------------------------------------------------------------
# Metadata
# ---------------------------------------------------------------------------------------------


def metadata(run: RunResult) -> dict[str, object]:
    """Everything the report needs besides the series: provenance, timings, outages, layout."""
    layout = run.filt.layout
    return {
        "format_version": FORMAT_VERSION,
        "tool": {"name": "replay", "version": foundation.__version__, "rerun_sdk": rr.__version__},
        "properties": run.properties,
        "timings": run.timings,
        "outages": [[float(a), float(b)] for a, b in run.outages],
        "layout": {
            "blocks": list(layout.blocks),
            "names": layout.names,
            "display_units": {b: BLOCKS[b].display_unit for b in layout.blocks},
            "kinds": {b: BLOCKS[b].kind for b in layout.blocks},
        },
        "measurement_names": list(run.filt.measurement_names),
        "units": {q.name: {"value": q.unit, "error": q.error_unit} for q in NAV_QUANTITIES},
    }


def log_metadata(rec: rr.RecordingStream, run: RunResult) -> None:
    """The JSON document (read by the report) and flat recording properties (for the viewer)."""
    doc = metadata(run)
    rec.log(METADATA, rr.TextDocument(to_json(doc), media_type="text/plain"), static=True)
    flat = {k: v for k, v in flatten(doc).items() if isinstance(v, str | int | float | bool)}
    rec.send_property("run", rr.AnyValues(**flat))


def flatten(tree: object, prefix: str = "") -> dict[str, object]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``; lists stay whole, as JSON text."""
    if isinstance(tree, dict):
        out: dict[str, object] = {}
        for key, value in tree.items():
            out.update(flatten(value, f"{prefix}{key}."))
        return out
    if isinstance(tree, list | tuple | np.ndarray):
        return {prefix[:-1]: to_json(tree, indent=None)}
    return {prefix[:-1]: tree.item() if isinstance(tree, np.generic) else tree}


# ---------------------------------------------------------------------------------------------
# Navigation
# ---------------------------------------------------------------------------------------------


def nav_values(nav: NavSeries) -> dict[str, NDArray]:
    """The nine quantities of a NavSeries in recorded units (deg, m, m/s)."""
    euler = np.degrees(nav.euler)
    return {
        "latitude": np.degrees(nav.lat),
        "longitude": np.degrees(nav.lon),
        "height": np.asarray(nav.h, dtype=float),
        "v_north": nav.v_n[:, 0],
        "v_up": nav.v_n[:, 1],
        "v_east": nav.v_n[:, 2],
        "heading": np.mod(euler[:, 0], HEADING_PERIOD_DEG),
        "pitch": euler[:, 1],
        "roll": euler[:, 2],
    }


def log_navigation(rec: rr.RecordingStream, run: RunResult) -> None:
    """Truth, estimate and the GNSS fixes the filter used, per quantity."""
    truth, est = nav_values(run.truth), nav_values(run.estimate)
    used = np.asarray(run.gnss_used, dtype=bool)
    gnss = {k: v[used] for k, v in nav_values(run.gnss).items()}
    for q in NAV_QUANTITIES:
        send_series(rec, nav_path(q.name, "truth"), run.truth.t, truth[q.name], bp.truth_line())
        send_series(
            rec, nav_path(q.name, "estimate"), run.estimate.t, est[q.name], bp.estimate_line()
        )
        # GNSS gives no attitude: skip series that hold nothing.
        if np.isfinite(gnss[q.name]).any():
            send_series(
                rec, nav_path(q.name, "gnss"), run.gnss.t[used], gnss[q.name], bp.gnss_points()
            )


def nav_errors(run: RunResult) -> dict[str, NDArray]:
    """estimate - truth per quantity in error units (m, m/s, arcmin)."""
    err = run.errors()
    att = err["attitude"] * BLOCKS["attitude"].display_scale
    pos, vel = err["position"], err["velocity"]
    return {
        "latitude": pos[:, 0],
        "longitude": pos[:, 2],
        "height": pos[:, 1],
        "v_north": vel[:, 0],
        "v_up": vel[:, 1],
        "v_east": vel[:, 2],
        "heading": att[:, 0],
        "pitch": att[:, 1],
        "roll": att[:, 2],
        "radial": err["radial"],
    }


def nav_sigmas(run: RunResult) -> dict[str, NDArray]:
    """The filter's 1 sigma per quantity in error units; position rad -> m on the truth."""
    layout, sigma = run.filt.layout, run.filt.sigma
    lat, h = run.truth.lat, run.truth.h
    m, n = earth.principal_radii(lat)
    metres = {"position/lat": m + h, "position/lon": (n + h) * np.cos(lat)}
    out = {}
    for q in NAV_QUANTITIES:
        block, component = q.state.split("/")
        scale = metres.get(q.state, BLOCKS[block].display_scale)
        out[q.name] = sigma[:, layout.pos(block, component)] * scale
    out["radial"] = np.hypot(out["latitude"], out["longitude"])
    return out


def log_navigation_errors(rec: rr.RecordingStream, run: RunResult) -> None:
    """Each error with its +-3 sigma band, and the horizontal radial error with its 3 sigma."""
    err, sig = nav_errors(run), nav_sigmas(run)
    style = lines(BAND, bp.BAND_COLORS)
    for q in NAV_QUANTITIES:
        band = SIGMA_BAND * sig[q.name]
        send_series(
            rec, nav_error_path(q.name), run.t, np.stack([err[q.name], band, -band], 1), style
        )
    radial = np.stack([err["radial"], SIGMA_BAND * sig["radial"]], axis=1)
    send_series(rec, RADIAL, run.t, radial, lines((ERROR, PLUS_3SIGMA), bp.BAND_COLORS[:2]))


# ---------------------------------------------------------------------------------------------
# Filter
# ---------------------------------------------------------------------------------------------


def display_block(
    values: NDArray, layout: Layout, block: str, metres_per_rad: NDArray | None = None
) -> NDArray:
    """The columns of ``block`` in its display unit (:func:`displayed`)."""
    return displayed(values[:, layout.index[block]], block, metres_per_rad)


def displayed(values: NDArray, block: str, metres_per_rad: NDArray | None = None) -> NDArray:
    """A block's columns ``values`` (S, k) in its display unit.

    The position block (d lambda, d phi in rad, dh in m) is shown in metres east, north, up:
    ``metres_per_rad`` (S, 2) gives (N+h) cos(phi) and (M+h) at each step.
    """
    out = values * BLOCKS[block].display_scale  # a new array: scaled in place below
    if block == "position" and metres_per_rad is not None:
        out[:, :2] *= metres_per_rad
    return out


def log_filter_states(rec: rr.RecordingStream, run: RunResult) -> None:
    """Estimate, truth, error and sigma of every state, one entity per block and kind."""
    filt = run.filt
    scale = summary.metres_per_radian(run.estimate)
    for block in filt.layout.blocks:
        components = BLOCKS[block].components
        columns = filt.layout.index[block]
        estimate, truth = filt.estimate[:, columns], filt.truth[:, columns]
        # the error a block at a time (filt.error would hold every state's at once)
        series = {"estimate": estimate, "truth": truth, "error": estimate - truth}
        series["sigma"] = filt.sigma[:, columns]
        for kind, values in series.items():
            style = bp.component_lines(components, truth=kind == "truth")
            shown = displayed(values, block, scale)
            send_series(rec, filter_path(kind, block), run.t, shown, style)


def correlation(covariance: NDArray) -> NDArray:
    """P_ij / (sigma_i sigma_j) per step; 0 where a variance is 0 or negative."""
    with np.errstate(divide="ignore", invalid="ignore"):
        sd = np.sqrt(np.einsum("sii->si", covariance))
        rho = covariance / (sd[:, :, None] * sd[:, None, :])
    return np.nan_to_num(rho, nan=0.0, posinf=0.0, neginf=0.0)


def log_covariance(
    rec: rr.RecordingStream, t: NDArray, covariance: NDArray, layout: Layout | None = None
) -> None:
    """The posterior covariance (SI units) and its correlation matrix at every step; with the
    ``layout``, the legend of the correlation heat map (which state each row is)."""
    if layout is not None:
        legend = rr.TextDocument(bp.correlation_legend(layout), media_type="text/markdown")
        rec.log(bp.CORRELATION_LEGEND, legend, static=True)
    send_tensors(rec, COVARIANCE, t, covariance, lambda p: p.astype(TENSOR_DTYPE))
    send_tensors(rec, CORRELATION, t, covariance, lambda p: correlation(p).astype(TENSOR_DTYPE))


def nis_bounds(m: int) -> tuple[float, float]:
    """The two-sided :data:`NIS_CONFIDENCE` chi-square interval for ``m`` degrees of freedom."""
    return summary.chi2_band(m)


def log_innovations(rec: rr.RecordingStream, t: NDArray, filt: FilterSeries) -> None:
    """Each innovation with +-3 sigma where measured; NIS with its chi-square bounds."""
    style = lines(BAND, bp.BAND_COLORS)
    for j, name in enumerate(filt.measurement_names):
        nu, s = filt.innovation[:, j], SIGMA_BAND * filt.innovation_sigma[:, j]
        ok = np.isfinite(nu)
        send_series(rec, innovation_path(name), t[ok], np.stack([nu, s, -s], 1)[ok], style)
    ok = np.isfinite(filt.nis)
    send_series(rec, NIS, t[ok], filt.nis[ok], lines(["NIS"], [bp.ESTIMATE]))
    send_bounds(rec, NIS_BOUNDS, t, nis_bounds(len(filt.measurement_names)))


def send_bounds(
    rec: rr.RecordingStream, path: str, t: NDArray, bounds: tuple[float, float]
) -> None:
    """Constant ``[lower, upper]`` lines over the run, logged at its first and last step."""
    ends = np.array([t[0], t[-1]])
    values = np.array([bounds, bounds])
    send_series(rec, path, ends, values, lines(["lower", "upper"], bp.BAND_COLORS[1:], 1.0))


def log_nees(rec: rr.RecordingStream, run: RunResult) -> None:
    """The navigation NEES at every step (float64, as the run summary computes it) and its
    two-sided chi-square bounds."""
    nees = summary.navigation_nees(run)
    send_series(rec, NEES, run.t, nees, lines(["NEES"], [bp.ESTIMATE]))
    send_bounds(rec, NEES_BOUNDS, run.t, summary.chi2_band(run.filt.layout.navigation.stop))


def log_observability(rec: rr.RecordingStream, t: NDArray, filt: FilterSeries) -> None:
    """mu (log10 of the pseudo-determinant within the rank of the prior-scaled M^T M) and every
    log10 mu_i, logged even when NaN (not computed yet); +inf where a state is in the null
    space, which a line shows as a gap, so a lane per state says it (:func:`log_null_space`)."""
    send_series(rec, MU, t, filt.mu, lines(["log10 mu within the rank"], [bp.ESTIMATE]))
    for block in filt.layout.blocks:
        style = bp.component_lines(BLOCKS[block].components)
        send_series(rec, mu_i_path(block), t, filt.mu_i[:, filt.layout.index[block]], style)
    log_null_space(rec, t, filt)


def null_space_states(mu_i: NDArray) -> tuple[NDArray, list[str]]:
    """Where one state's mu_i (S,) changes between observable (finite), in the null space (+inf)
    and not computed (NaN): the step indices of the changes and the new states."""
    names = list(bp.NULL_SPACE_COLORS)  # observable, in the null space, not computed
    code = np.where(np.isnan(mu_i), 2, np.where(np.isinf(mu_i), 1, 0))
    change = np.r_[True, code[1:] != code[:-1]] if len(code) else np.zeros(0, bool)
    idx = np.nonzero(change)[0]
    return idx, [names[c] for c in code[idx]]


def log_null_space(rec: rr.RecordingStream, t: NDArray, filt: FilterSeries) -> None:
    """A state lane per state (``null_space/<block>/<component>``)."""
    values = list(bp.NULL_SPACE_COLORS)
    colors = bp.rgba([bp.NULL_SPACE_COLORS[v] for v in values])
    config = rr.StateConfiguration(values=values, colors=colors)
    for i, name in enumerate(filt.layout.names):
        path = bp.null_space_path(name)
        idx, states = null_space_states(filt.mu_i[:, i])
        if not len(idx):
            continue
        rec.log(path, config, static=True)
        rec.send_columns(
            path, indexes=time_columns(t[idx]), columns=rr.StateChange.columns(state=states)
        )


# ---------------------------------------------------------------------------------------------
# Events and phases
# ---------------------------------------------------------------------------------------------


def log_events(rec: rr.RecordingStream, run: RunResult) -> None:
    """Every RunResult event as a text-log line at its time."""
    if not run.events:
        return
    t = np.array([e.t for e in run.events])
    text = [f"{e.kind}: {e.text}" for e in run.events]
    level = ["WARN" if e.kind in WARNING_EVENTS else "INFO" for e in run.events]
    rec.send_columns(
        EVENTS, indexes=time_columns(t), columns=rr.TextLog.columns(text=text, level=level)
    )


def flight_phases(run: RunResult) -> tuple[list[float], list[str]]:
    """Times and names of the flight phase, from alignment_end / takeoff / landing events."""
    changes = [e for e in sorted(run.events, key=lambda e: e.t) if e.kind in FLIGHT_STATE_AFTER]
    first = FLIGHT_STATE_BEFORE[changes[0].kind] if changes else UNKNOWN_STATE
    times = [float(run.gnss.t[0])] + [e.t for e in changes]  # from the record's start
    return times, [first] + [FLIGHT_STATE_AFTER[e.kind] for e in changes]


def gnss_phases(run: RunResult) -> tuple[list[float], list[str]]:
    """Times and names of GNSS availability, from RunResult.outages."""
    times, states = [float(run.gnss.t[0])], [GNSS_AVAILABLE]
    for start, end in sorted(run.outages):
        times += [start, end]
        states += [GNSS_OUTAGE, GNSS_AVAILABLE]
    return times, states


def log_phases(rec: rr.RecordingStream, run: RunResult) -> None:
    """Flight phase and GNSS availability as state lanes."""
    for path, (times, states) in (
        (PHASE_FLIGHT, flight_phases(run)),
        (PHASE_GNSS, gnss_phases(run)),
    ):
        values = list(bp.STATE_COLORS)
        rec.log(
            path,
            rr.StateConfiguration(values=values, colors=[bp.STATE_COLORS[v] for v in values]),
            static=True,
        )
        rec.send_columns(
            path,
            indexes=time_columns(np.array(times)),
            columns=rr.StateChange.columns(state=states),
        )


# ---------------------------------------------------------------------------------------------
# Map and attitude
# ---------------------------------------------------------------------------------------------


def lat_lon(nav: NavSeries, mask: NDArray | None = None) -> NDArray:
    """(K, 2) degrees, the format of rerun's geo archetypes."""
    out = np.degrees(np.stack([nav.lat, nav.lon], axis=1))
    return out if mask is None else out[mask]


def in_outage(t: NDArray, outages: Sequence[tuple[float, float]]) -> list[NDArray]:
    """One boolean mask of ``t`` per outage."""
    return [(t >= start) & (t <= end) for start, end in outages]


def log_map(rec: rr.RecordingStream, run: RunResult) -> None:
    """Tracks, fixes and the aircraft as geo entities; the estimate inside outages stands out."""
    truth, est = lat_lon(run.truth), lat_lon(run.estimate)
    rec.log(f"{MAP}/truth", rr.GeoLineStrings(lat_lon=[truth], colors=bp.TRUTH), static=True)
    rec.log(f"{MAP}/estimate", rr.GeoLineStrings(lat_lon=[est], colors=bp.ESTIMATE), static=True)
    stretches = [est[m] for m in in_outage(run.estimate.t, run.outages) if m.sum() > 1]
    if stretches:
        outage = rr.GeoLineStrings(lat_lon=stretches, colors=bp.OUTAGE, radii=bp.OUTAGE_RADIUS)
        rec.log(f"{MAP}/estimate_outage", outage, static=True)
    used = np.asarray(run.gnss_used, dtype=bool)
    for name, mask, color in (("gnss", used, bp.GNSS), ("gnss_withheld", ~used, bp.WITHHELD)):
        if mask.any():
            points = rr.GeoPoints(
                lat_lon=lat_lon(run.gnss, mask), colors=color, radii=bp.FIX_RADIUS
            )
            rec.log(f"{MAP}/{name}", points, static=True)
    for name, track, color in (("truth", truth, bp.TRUTH), ("estimate", est, bp.ESTIMATE)):
        path = f"{MAP}/aircraft/{name}"
        rec.log(path, rr.GeoPoints.from_fields(colors=color, radii=bp.AIRCRAFT_RADIUS), static=True)
        send_rows(
            rec, path, run.t, lambda rows, tr=track: rr.GeoPoints.columns(positions=tr[rows]), 2
        )


def log_attitude(rec: rr.RecordingStream, run: RunResult) -> None:
    """A small aircraft turned by the estimated C_nb, in a N-up-E scene."""
    # The scene's X, Y, Z are N, H(up), E: forward, up, right for a viewer looking north.
    rec.log(ATTITUDE, rr.ViewCoordinates.FUR, static=True)
    outline = rr.Boxes3D(
        half_sizes=AIRCRAFT_HALF_SIZES, centers=AIRCRAFT_CENTERS, colors=bp.ESTIMATE
    )
    axes = rr.Arrows3D(
        vectors=BODY_AXES, colors=bp.rgba(bp.COMPONENT_COLORS[:3]), labels=["X", "Y", "Z"]
    )
    rec.log(ATTITUDE_BODY, outline, static=True)
    rec.log(ATTITUDE_AXES, axes, static=True)
    euler = run.estimate.euler
    send_rows(
        rec,
        ATTITUDE_BODY,
        run.t,
        lambda rows: rr.Transform3D.columns(mat3x3=mat3x3_column(euler2mat(euler[rows]))),
        9,
    )
