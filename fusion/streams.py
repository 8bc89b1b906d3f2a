"""The streams that ingest writes to MCAP and fusion reads back: plain numpy arrays, by name
(the data contract between the two, so it lives in the lower layer).

Times are seconds since the first telemetry sample (the MCAP log time is the same in
nanoseconds). IMU increment k covers ``[truth.t[k], truth.t[k+1]]`` and is stamped at its end,
``imu.t[k] == truth.t[k+1]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from numpy.typing import NDArray


@dataclass
class ImuStream:
    """Increments over each step, body axes (X fwd, Y up, Z right).

    t : (K,) s, end of each step; dt : (K,) s; dtheta : (K, 3) rad; dvel : (K, 3) m/s.
    """

    t: NDArray
    dt: NDArray
    dtheta: NDArray
    dvel: NDArray


@dataclass
class NavSeries:
    """A navigation solution over time (truth, or an estimate).

    t : (S,) s; lat, lon : (S,) rad; h : (S,) m; v_n : (S, 3) m/s on (N, H, E);
    euler : (S, 3) rad, (psi, theta, gamma).
    """

    t: NDArray
    lat: NDArray
    lon: NDArray
    h: NDArray
    v_n: NDArray
    euler: NDArray


@dataclass
class TruthStream(NavSeries):
    """The consistent motion at the output rate: a :class:`NavSeries` of K+1 samples, one at
    each IMU step's start and the last at the end of the last step."""


@dataclass
class GnssStream:
    """Antenna fixes.

    t : (G,) s; lat, lon : (G,) rad; h : (G,) m; v_n : (G, 3) m/s on (N, H, E);
    sigma_pos : (G, 3) m, 1-sigma on (N, H, E); sigma_vel : (G, 3) m/s on (N, H, E).
    """

    t: NDArray
    lat: NDArray
    lon: NDArray
    h: NDArray
    v_n: NDArray
    sigma_pos: NDArray
    sigma_vel: NDArray


@dataclass
class BaroStream:
    """Barometric height. t : (B,) s; h : (B,) m; sigma : (B,) m."""

    t: NDArray
    h: NDArray
    sigma: NDArray


@dataclass
class Streams:
    """Everything one ingest run produces.

    ``telemetry`` holds the input rows as read (column name to float array, same length).
    ``metadata`` maps a name to a JSON-serialisable dict (``profile``, ``errors``, ``run``...).
    """

    imu: ImuStream
    truth: TruthStream
    gnss: GnssStream
    baro: BaroStream
    telemetry: dict[str, NDArray] = field(default_factory=dict)
    metadata: dict[str, dict] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.truth.t[-1] - self.truth.t[0])
