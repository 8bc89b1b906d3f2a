"""The default layout embedded in every recording, and the colours the writer gives series.

Tabs: Overview (map, 3D attitude, altitude profile, radial error with 3 sigma, flight phase and
GNSS lanes, events), Navigation (truth, estimate and GNSS per quantity), Navigation errors (per
quantity with +-3 sigma), Instrument errors (estimate against truth per instrument block),
Covariance (the correlation tensor with a legend of its states, sigma per block), Observability
(mu, a null-space lane per state, mu_i per block), Innovations (per measurement component with
+-3 sigma, NIS with its chi-square bounds).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from fusion.states import BLOCKS, Layout
from recordings import (
    ATTITUDE,
    CORRELATION,
    EVENTS,
    FILTER,
    MAP,
    MU,
    NAV_QUANTITIES,
    NIS,
    NIS_BOUNDS,
    PHASE_FLIGHT,
    PHASE_GNSS,
    RADIAL,
    TIMELINE,
    filter_path,
    innovation_path,
    mu_i_path,
    nav_error_path,
    nav_group,
)

# Colours, RGBA. Truth is pale and thin so the estimate reads on top of it.
TRUTH = 0xB0BEC5FF
ESTIMATE = 0xFF9800FF
GNSS = 0x26C6DAFF
WITHHELD = 0x9E9E9EFF
OUTAGE = 0xE53935FF
BAND_COLORS = (ESTIMATE, 0xEF5350FF, 0xEF5350FF)  #: error, +3 sigma, -3 sigma
COMPONENT_COLORS = (0xE53935FF, 0x43A047FF, 0x1E88E5FF, 0xFDD835FF, 0x8E24AAFF, 0x00ACC1FF)
TRUTH_COLORS = (0xEF9A9AFF, 0xA5D6A7FF, 0x90CAF9FF, 0xFFF59DFF, 0xCE93D8FF, 0x80DEEAFF)
STATE_COLORS = {
    "alignment": 0x8E24AAFF,
    "ground": 0x795548FF,
    "airborne": 0x1E88E5FF,
    "available": 0x43A047FF,
    "outage": 0xE53935FF,
    "unknown": 0x9E9E9EFF,
}
TRUTH_WIDTH = 1.0
LINE_WIDTH = 1.5
FIX_SIZE = 2.0  #: GNSS markers in time series, UI points
FIX_RADIUS = rr.components.Radius.ui_points(2.0)
OUTAGE_RADIUS = rr.components.Radius.ui_points(3.0)
AIRCRAFT_RADIUS = rr.components.Radius.ui_points(6.0)
GRID_COLUMNS = 3
OVERVIEW_SHARES = (3.0, 2.0)  #: map column against plots column
INSTRUMENT_TITLES = {
    "gyro_bias": "gyro bias",
    "accel_bias": "accelerometer bias",
    "gyro_scale": "gyro scale factor",
    "accel_scale": "accelerometer scale factor",
    "gyro_misalignment": "gyro misalignment",
    "accel_misalignment": "accelerometer misalignment",
}


# ---------------------------------------------------------------------------------------------
# Series styles (logged static by the writer)
# ---------------------------------------------------------------------------------------------


def rgba(colors: Sequence[int]) -> np.ndarray:
    """Colours as uint32 RGBA: rerun reads a plain list of 3 or 4 ints as one colour."""
    return np.asarray(colors, dtype=np.uint32)


def truth_line() -> rr.SeriesLines:
    return rr.SeriesLines(names=["truth"], colors=[TRUTH], widths=[TRUTH_WIDTH])


def estimate_line() -> rr.SeriesLines:
    return rr.SeriesLines(names=["estimate"], colors=[ESTIMATE], widths=[LINE_WIDTH])


def gnss_points() -> rr.SeriesPoints:
    return rr.SeriesPoints(names=["GNSS"], colors=[GNSS], marker_sizes=[FIX_SIZE])


def component_lines(components: Sequence[str], truth: bool = False) -> rr.SeriesLines:
    """One named, coloured line per component; truth pale and thin."""
    colors = TRUTH_COLORS if truth else COMPONENT_COLORS
    width = TRUTH_WIDTH if truth else LINE_WIDTH
    k = len(components)
    return rr.SeriesLines(names=list(components), colors=rgba(colors[:k]), widths=[width] * k)


def whole_flight() -> rrb.TimeAxis:
    """A time axis over the whole recording (the default is a minute around the cursor)."""
    everything = rrb.TimeRange(
        start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )
    return rrb.TimeAxis(view_range=everything)


def series_view(**kwargs) -> rrb.TimeSeriesView:
    """A time-series view showing the whole flight."""
    return rrb.TimeSeriesView(axis_x=whole_flight(), **kwargs)


def _abs(path: str) -> str:
    return f"/{path}"


# ---------------------------------------------------------------------------------------------
# Tabs
# ---------------------------------------------------------------------------------------------


def overview() -> rrb.Container:
    map_view = rrb.MapView(origin=_abs(MAP), name="Track (estimate inside outages in red)")
    attitude = rrb.Spatial3DView(origin=_abs(ATTITUDE), name="Attitude (estimate)")
    plots = rrb.Vertical(
        series_view(origin=_abs(nav_group("height")), name="Altitude, m"),
        series_view(origin=_abs(RADIAL), name="Radial horizontal error, m, with 3 sigma"),
        rrb.StateTimelineView(
            origin="/phase",
            contents=[_abs(PHASE_FLIGHT), _abs(PHASE_GNSS)],
            name="Phases",
            time_view=whole_flight(),
        ),
        rrb.TextLogView(origin=_abs(EVENTS), name="Events"),
    )
    left = rrb.Vertical(map_view, attitude, row_shares=OVERVIEW_SHARES)
    return rrb.Horizontal(left, plots, column_shares=OVERVIEW_SHARES, name="Overview")


def navigation() -> rrb.Container:
    views = [
        series_view(origin=_abs(nav_group(q.name)), name=f"{q.label}, {q.unit}")
        for q in NAV_QUANTITIES
    ]
    return rrb.Grid(*views, grid_columns=GRID_COLUMNS, name="Navigation")


def navigation_errors() -> rrb.Container:
    views = [
        series_view(
            origin=_abs(nav_error_path(q.name)), name=f"{q.label} error, {q.error_unit}, +-3 sigma"
        )
        for q in NAV_QUANTITIES
    ]
    return rrb.Grid(*views, grid_columns=GRID_COLUMNS, name="Navigation errors")


def instrument_view(block: str) -> rrb.View:
    """Estimate (bold) against truth (pale, 'x truth' in the legend) for one block."""
    spec = BLOCKS[block]
    truth_path = _abs(filter_path("truth", block))
    truth_names = [f"{c} truth" for c in spec.components]
    k = len(spec.components)
    truth_style = rr.SeriesLines(
        names=truth_names, colors=rgba(TRUTH_COLORS[:k]), widths=[TRUTH_WIDTH] * k
    )
    return series_view(
        origin=_abs(FILTER),
        contents=[_abs(filter_path("estimate", block)), truth_path],
        name=f"{INSTRUMENT_TITLES.get(block, block)}, {spec.display_unit}",
        overrides={truth_path: truth_style.visualizer()},
    )


def instrument_errors(layout: Layout) -> rrb.Container:
    views = [instrument_view(b) for b in layout.instrument_blocks]
    return rrb.Grid(*views, grid_columns=min(GRID_COLUMNS, len(views)), name="Instrument errors")


#: the legend of the correlation heat map: which state each row and column is
CORRELATION_LEGEND = "legend/correlation"


def correlation_legend(layout: Layout) -> str:
    """Markdown: the row/column index of every state of the correlation tensor, by block in the
    registry's order (a tensor cannot carry labels per index)."""
    out = [
        "**Posterior correlation** rho_ij = P_ij / (sigma_i sigma_j), dimensionless, -1 (cyan) "
        "to +1 (yellow), at the time cursor. Row and column i are state i:",
        "",
        "| rows / columns | block | states | unit |",
        "|---|---|---|---|",
    ]
    for b in layout.blocks:
        idx = layout.index[b]
        comps = ", ".join(BLOCKS[b].components)
        out.append(f"| {idx.start}-{idx.stop - 1} | {b} | {comps} | {BLOCKS[b].unit} |")
    return "\n".join(out)


def covariance(layout: Layout) -> rrb.Container:
    """Covariance and correlation side by side, the sigma of every block below."""
    diverging = rrb.TensorScalarMapping(colormap=rr.components.Colormap.CyanToYellow)
    # P itself stays in the file (filter/covariance, SI) but is not shown: its variances span
    # 1e-16 rad^2 to m^2, so a heat map of it is one flat colour; the correlation is readable.
    heat = rrb.TensorView(
        origin=_abs(CORRELATION),
        name="Posterior correlation rho_ij, -1 (cyan) to +1 (yellow); rows, columns: states",
        scalar_mapping=diverging,
    )
    legend = rrb.TextDocumentView(origin=_abs(CORRELATION_LEGEND), name="Correlation: which state")
    tensors = rrb.Horizontal(heat, legend, column_shares=[3, 2])
    sigmas = rrb.Grid(
        *[
            series_view(
                origin=_abs(filter_path("sigma", b)), name=f"sigma {b}, {BLOCKS[b].display_unit}"
            )
            for b in layout.blocks
        ],
        grid_columns=GRID_COLUMNS,
    )
    return rrb.Vertical(tensors, sigmas, name="Covariance")


#: one state lane per state: is its direction in the null space of the sliding window (mu_i
#: infinite, a gap in its mu_i line) or not (outside ``observability/**``, whose entities are
#: all scalar series)
NULL_SPACE = "null_space"
NULL_SPACE_COLORS = {
    "observable": 0x43A047FF,
    "in the null space": 0xE53935FF,
    "not computed": 0x9E9E9EFF,
}


def null_space_path(state: str) -> str:
    """``null_space/<block>/<component>``."""
    return f"{NULL_SPACE}/{state}"


def observability(layout: Layout) -> rrb.Container:
    mu_i = [
        series_view(
            origin=_abs(mu_i_path(b)),
            name=f"mu_i {b}: log10 max_j |M+_ij|, prior-scaled (gap: in the null space)",
        )
        for b in layout.blocks
    ]
    mu = series_view(
        origin=_abs(MU),
        name="mu: log10 pseudo-determinant of the prior-scaled M^T M within its rank "
        "(eq. 17, 600 s window)",
    )
    lanes = rrb.StateTimelineView(
        origin=_abs(NULL_SPACE),
        name="Per state: in the null space (red, mu_i infinite) or observable (green)",
        time_view=whole_flight(),
    )
    return rrb.Vertical(
        mu,
        lanes,
        rrb.Grid(*mu_i, grid_columns=GRID_COLUMNS, name="mu_i"),
        row_shares=[1, 3, 3],
        name="Observability",
    )


def innovations(measurement_names: Sequence[str]) -> rrb.Container:
    views = [
        series_view(origin=_abs(innovation_path(m)), name=f"innovation {m}, +-3 sigma")
        for m in measurement_names
    ]
    nis = series_view(
        origin="/filter/nis",
        contents=[_abs(NIS), _abs(NIS_BOUNDS)],
        name="NIS with chi-square 95 % bounds",
    )
    return rrb.Grid(*views, nis, grid_columns=GRID_COLUMNS, name="Innovations")


def default_blueprint(layout: Layout, measurement_names: Sequence[str]) -> rrb.Blueprint:
    """The screen a user gets on opening the file: tabs, on the flight_time timeline.

    Parameters
    ----------
    layout : Layout
        The filter's state layout (33 or 15 states): decides the instrument and sigma views.
    measurement_names : sequence of str
        One innovation view per name.
    """
    tabs = rrb.Tabs(
        overview(),
        navigation(),
        navigation_errors(),
        instrument_errors(layout),
        covariance(layout),
        observability(layout),
        innovations(measurement_names),
        active_tab=0,
    )
    return rrb.Blueprint(
        tabs,
        rrb.TimePanel(timeline=TIMELINE),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
        collapse_panels=False,
    )
