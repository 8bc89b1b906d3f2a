"""The RTS smoother's solution in a run's recording: ``smoother/...`` beside the filter's
entities, a "Smoother" tab, and the rows of its comparison with the filter for the summary.
The smoother itself is :mod:`fusion.smoother`.
"""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from fusion.result import RunResult
from fusion.smoother import Smoothed, as_result
from fusion.states import BLOCKS
from recordings import BAND, ERROR, NAV_QUANTITIES, PLUS_3SIGMA, SIGMA_BAND, TIMELINE, rrd
from recordings import blueprint as bp
from recordings.series import lines, send_series

SMOOTHER = "smoother"


def log_smoother(rec, result: RunResult, sm: Smoothed) -> None:
    """Log the smoothed solution and its sigma under ``smoother/...``:

    ``smoother/nav/<q>`` the smoothed solution (deg, m, m/s), ``smoother/nav_error/<q>``
    [error, +3sigma, -3sigma], ``smoother/nav_error/radial`` [error, +3sigma],
    ``smoother/radial_vs_filter`` [filter, smoother] radial errors, m, and
    ``smoother/estimate/<block>``, ``smoother/sigma/<block>`` (display units).
    """
    smr = as_result(result, sm)
    values = rrd.nav_values(smr.estimate)
    err, sig = rrd.nav_errors(smr), rrd.nav_sigmas(smr)
    band_style = lines(BAND, bp.BAND_COLORS)
    for q in NAV_QUANTITIES:
        send_series(rec, f"{SMOOTHER}/nav/{q.name}", sm.t, values[q.name], bp.estimate_line())
        band = SIGMA_BAND * sig[q.name]
        send_series(
            rec,
            f"{SMOOTHER}/nav_error/{q.name}",
            sm.t,
            np.stack([err[q.name], band, -band], 1),
            band_style,
        )
    radial = np.stack([err["radial"], SIGMA_BAND * sig["radial"]], axis=1)
    send_series(
        rec,
        f"{SMOOTHER}/nav_error/radial",
        sm.t,
        radial,
        lines((ERROR, PLUS_3SIGMA), bp.BAND_COLORS[:2]),
    )
    both = np.stack([result.errors()["radial"], err["radial"]], axis=1)
    send_series(
        rec,
        f"{SMOOTHER}/radial_vs_filter",
        sm.t,
        both,
        lines(("filter", "smoother"), bp.BAND_COLORS[:2]),
    )
    for kind, vals in (("estimate", smr.filt.estimate), ("sigma", smr.filt.sigma)):
        for block in sm.layout.blocks:
            style = bp.component_lines(BLOCKS[block].components)
            send_series(
                rec,
                f"{SMOOTHER}/{kind}/{block}",
                sm.t,
                rrd.display_block(vals, sm.layout, block),
                style,
            )


def smoother_tab():
    """A blueprint tab for the ``smoother/...`` entities."""
    views = [
        rrb.TimeSeriesView(
            origin=f"/{SMOOTHER}/radial_vs_filter", name="Radial error, m: filter vs smoother"
        ),
        rrb.TimeSeriesView(
            origin=f"/{SMOOTHER}/nav_error/radial", name="Smoothed radial error, m, with 3 sigma"
        ),
    ] + [
        rrb.TimeSeriesView(
            origin=f"/{SMOOTHER}/nav_error/{q.name}",
            name=f"smoothed {q.label} error, {q.error_unit}, +-3 sigma",
        )
        for q in NAV_QUANTITIES
    ]
    return rrb.Grid(*views, grid_columns=3, name="Smoother")


def write_recording(result: RunResult, sm: Smoothed, path, force: bool = True):
    """The run's ``.rrd`` as :func:`recordings.rrd.write` makes it, plus the ``smoother/...``
    entities and a "Smoother" tab (all or nothing, like the writer)."""
    base = bp.default_blueprint(result.filt.layout, result.filt.measurement_names)
    tabs = rrb.Tabs(*base.root_container.contents, smoother_tab(), active_tab=0)
    blueprint = rrb.Blueprint(
        tabs,
        rrb.TimePanel(timeline=TIMELINE),
        rrb.SelectionPanel(state="collapsed"),
        auto_views=False,
        collapse_panels=False,
    )
    layout, names = result.filt.layout, result.filt.measurement_names
    with rrd.open_recording(
        path, layout, names, result.properties, force=force, blueprint=blueprint
    ) as recorder:
        recorder.run(result)
        log_smoother(recorder.rec, result, sm)
    return path


def summary_rows(comparison: list[dict[str, float]]) -> list[list[str]]:
    """Rows ``[figure, filter, smoother]`` of :func:`outage_comparison`, for the run summary."""
    rows = []
    for o in comparison:
        head = f"outage {o['start_s']:.0f}-{o['end_s']:.0f} s"
        rows += [
            [
                f"{head}: radial error at end",
                f"{o['filter_radial_end_m']:.1f} m (1σ {o['filter_sigma_end_m']:.1f})",
                f"{o['smoother_radial_end_m']:.1f} m (1σ {o['smoother_sigma_end_m']:.1f})",
            ],
            [
                "  max radial error within",
                f"{o['filter_radial_max_m']:.1f} m",
                f"{o['smoother_radial_max_m']:.1f} m (max 1σ {o['smoother_sigma_max_m']:.1f})",
            ],
            [
                "  RMS radial error within",
                f"{o['filter_radial_rms_m']:.1f} m",
                f"{o['smoother_radial_rms_m']:.1f} m",
            ],
            [
                "  reduction by the smoother (max, RMS)",
                "",
                f"{o['reduction_max'] * 100:.1f} %, {o['reduction_rms'] * 100:.1f} %",
            ],
        ]
    return rows
