"""recordings: one replay run as a Rerun ``.rrd`` file, and the way back into numbers.

Modules: :mod:`recordings.rrd` (the writer; its time axes and series :mod:`recordings.series`,
its tensor columns :mod:`recordings.tensors`), :mod:`recordings.blueprint` (the default layout
embedded in each file), :mod:`recordings.reader` (entity paths back into pandas and numpy
through ``rerun.chunk.RrdReader``), :mod:`recordings.report` (the run summary from a file alone).

Timeline
    ``flight_time``, a duration: seconds since the first telemetry sample (``RunResult.t``).
    Nothing else is indexed (the wall-clock ``log_time`` and ``log_tick`` are switched off so
    that two recordings of the same run hold the same values).

Entity paths
    ``<q>`` is one of the nine navigation quantities of :data:`NAV_QUANTITIES` (``latitude``,
    ``longitude``, ``height``, ``v_north``, ``v_up``, ``v_east``, ``heading``, ``pitch``,
    ``roll``); ``<block>`` a state block of :data:`fusion.states.BLOCKS` (``gyro_bias``...).
    An entity that carries several series (``[a, b]`` below) reads back as the columns
    ``<entity>/a``, ``<entity>/b`` (see :func:`recordings.reader.load`); an entity with one
    series reads back as the column ``<entity>``.

    ::

        run/metadata                   static TextDocument, JSON: properties, timings, outages,
                                       state layout, measurement names, tool and format version
        __properties/run               the same, flattened ("properties.input.sha256"...), as
                                       recording properties the viewer lists with the recording
        nav/<q>/truth                  truth; deg, m, m/s (heading in [0, 360) deg)
        nav/<q>/estimate               the corrected INS solution, same units
        nav/<q>/gnss                   the GNSS fixes the filter used (points, at fix times)
        nav_error/<q>                  [error, +3sigma, -3sigma]: estimate - truth and the filter's
                                       band; m (latitude -> north, longitude -> east), m/s, arcmin
        nav_error/radial               [error, +3sigma]: horizontal radial error, m
        filter/estimate/<block>        one series per component (x, y, z / xy ... / lon, lat, h),
        filter/truth/<block>           in the block's display unit (deg/h, ug, ppm, arcsec;
        filter/error/<block>           navigation blocks as in the state: rad, rad, m; m/s;
        filter/sigma/<block>           arcmin) -- so ``filter/sigma/gyro_bias/x`` is a column
        filter/covariance              Tensor (n, n) float32 per filter step, SI state units
        filter/correlation             Tensor (n, n) float32 per filter step
        filter/innovation/<name>       [innovation, +3sigma, -3sigma], steps with a measurement
        filter/nis/value               normalised innovation squared, steps with a measurement
        filter/nis/chi2_95             [lower, upper]: two-sided 95 % chi-square bounds for m
                                       measurement components, at the first and last step
        observability/mu               log10 mu of the scaled system per filter step
        observability/mu_i/<block>     log10 mu_i per state, one series per component
                                       (+inf: in the null space; see fusion.observability)
        null_space/<block>/<c>         StateChange per state: "null space" where mu_i is +inf
        legend/correlation             static TextDocument: the state of each row and column
                                       of filter/correlation
        filter/nees/value              navigation NEES per step, float64 (what the summary uses)
        filter/nees/chi2_95            [lower, upper]: its two-sided 95 % chi-square bounds
        events                         TextLog: ``kind: text`` at each RunResult event
        phase/flight                   StateChange: alignment, ground, airborne
        phase/gnss                     StateChange: available, outage
        map/truth                      static GeoLineStrings, the true track
        map/estimate                   static GeoLineStrings, the estimated track
        map/estimate_outage            static GeoLineStrings, the estimated track inside each outage
        map/gnss                       static GeoPoints, fixes used
        map/gnss_withheld              static GeoPoints, fixes withheld (inside outages)
        map/aircraft/truth             GeoPoints per step, where the aircraft is
        map/aircraft/estimate          GeoPoints per step, where the filter puts it
        attitude                       static ViewCoordinates: X north, Y up, Z east
        attitude/body                  Transform3D per step (estimated C_nb) and a static
                                       aircraft outline in body axes (X fwd, Y up, Z right)
        attitude/body/axes             static Arrows3D, the body axes X, Y, Z

Several series share one entity (a block's components, an error and its band) because
columnar logging of a k-wide entity is an order of magnitude faster and smaller than k
entities, and because one plot per entity is what the viewer shows anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

TIMELINE = "flight_time"
#: the same instants as UTC timestamps, where the flight's UTC start is known
UTC_TIMELINE = "utc"
APPLICATION_ID = "replay"
FORMAT_VERSION = 1  #: bumped when the entity layout changes incompatibly

METADATA = "run/metadata"
NAV = "nav"
NAV_ERROR = "nav_error"
RADIAL = "nav_error/radial"
FILTER = "filter"
FILTER_KINDS = ("estimate", "truth", "error", "sigma")
COVARIANCE = "filter/covariance"
CORRELATION = "filter/correlation"
INNOVATION = "filter/innovation"
NIS = "filter/nis/value"
NIS_BOUNDS = "filter/nis/chi2_95"
MU = "observability/mu"
MU_I = "observability/mu_i"
EVENTS = "events"
PHASE_FLIGHT = "phase/flight"
PHASE_GNSS = "phase/gnss"
MAP = "map"
ATTITUDE = "attitude"
ATTITUDE_BODY = "attitude/body"
ATTITUDE_AXES = "attitude/body/axes"

NAV_SOURCES = ("truth", "estimate", "gnss")
ERROR = "error"
PLUS_3SIGMA = "+3sigma"
MINUS_3SIGMA = "-3sigma"
BAND = (ERROR, PLUS_3SIGMA, MINUS_3SIGMA)
SIGMA_BAND = 3.0  #: the band drawn around errors and innovations, in sigma


@dataclass(frozen=True)
class NavQuantity:
    """One navigation quantity as recorded.

    name : entity-path segment; unit : of ``nav/<name>/*``; error_unit : of ``nav_error/<name>``;
    state : the ``block/component`` whose sigma bounds the error; label : for plots.
    """

    name: str
    unit: str
    error_unit: str
    state: str
    label: str


NAV_QUANTITIES = (
    NavQuantity("latitude", "deg", "m", "position/lat", "latitude (error north)"),
    NavQuantity("longitude", "deg", "m", "position/lon", "longitude (error east)"),
    NavQuantity("height", "m", "m", "position/h", "height"),
    NavQuantity("v_north", "m/s", "m/s", "velocity/north", "v_N"),
    NavQuantity("v_up", "m/s", "m/s", "velocity/up", "v_H (up)"),
    NavQuantity("v_east", "m/s", "m/s", "velocity/east", "v_E"),
    NavQuantity("heading", "deg", "arcmin", "attitude/heading", "heading psi"),
    NavQuantity("pitch", "deg", "arcmin", "attitude/pitch", "pitch theta"),
    NavQuantity("roll", "deg", "arcmin", "attitude/roll", "roll gamma"),
)


def filter_path(kind: str, block: str) -> str:
    """``filter/<kind>/<block>``, kind one of :data:`FILTER_KINDS`."""
    return f"{FILTER}/{kind}/{block}"


def nav_group(quantity: str) -> str:
    """``nav/<quantity>``: truth, estimate and GNSS of one quantity beneath it."""
    return f"{NAV}/{quantity}"


def nav_path(quantity: str, source: str) -> str:
    """``nav/<quantity>/<source>``, source one of :data:`NAV_SOURCES`."""
    return f"{nav_group(quantity)}/{source}"


def nav_error_path(quantity: str) -> str:
    """``nav_error/<quantity>``."""
    return f"{NAV_ERROR}/{quantity}"


def innovation_path(name: str) -> str:
    """``filter/innovation/<name>`` for one measurement component."""
    return f"{INNOVATION}/{name}"


def mu_i_path(block: str) -> str:
    """``observability/mu_i/<block>``."""
    return f"{MU_I}/{block}"
