"""The streams that ingest writes to MCAP and fusion reads back: plain numpy arrays, by name
(the data contract between the two, so it lives in the lower layer).

Times are seconds since the first telemetry sample (the MCAP log time is the same in
nanoseconds). IMU increment k covers ``[truth.t[k], truth.t[k+1]]`` and is stamped at its end,
``imu.t[k] == truth.t[k+1]``.

The 100 Hz streams, IMU and truth, are read through a few methods (``len``, ``block``,
``rows``, ``dt_median``, ``span``) rather than their arrays, so that a long flight need not be
held whole: :class:`ImuStream` and :class:`TruthStream` hold their arrays, and
:mod:`ingest.mcap_blocks` gives the same methods over an MCAP file, decoding only the chunks a
block needs (:class:`ImuSource`, :class:`TruthSource`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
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

    def __len__(self) -> int:
        return len(self.t)

    def block(self, start: int, stop: int) -> ImuStream:
        """Steps ``start .. stop - 1`` (views, not copies)."""
        sl = slice(start, stop)
        return ImuStream(self.t[sl], self.dt[sl], self.dtheta[sl], self.dvel[sl])

    def dt_median(self) -> float:
        """The median step, s: the stream's rate is its inverse."""
        return float(np.median(self.dt))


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

    @classmethod
    def empty(cls, n: int) -> TruthStream:
        """``n`` samples to be filled."""
        lat, lon, h, t = (np.empty(n) for _ in range(4))
        return cls(t=t, lat=lat, lon=lon, h=h, v_n=np.empty((n, 3)), euler=np.empty((n, 3)))

    def __len__(self) -> int:
        return len(self.t)

    def block(self, start: int, stop: int) -> TruthStream:
        """Samples ``start .. stop - 1`` (views, not copies)."""
        return TruthStream(*(getattr(self, name)[start:stop] for name in _TRUTH_ARRAYS))

    def rows(self, index: NDArray) -> TruthStream:
        """The samples at the (ascending) indices ``index`` (copies)."""
        i = np.asarray(index)
        return TruthStream(*(getattr(self, name)[i] for name in _TRUTH_ARRAYS))

    def span(self) -> tuple[float, float]:
        """The first and the last time, s."""
        return float(self.t[0]), float(self.t[-1])


_TRUTH_ARRAYS = ("t", "lat", "lon", "h", "v_n", "euler")


class ImuSource(Protocol):
    """What the filter reads of an IMU stream: :class:`ImuStream`, or one stored in a file."""

    def __len__(self) -> int: ...
    def block(self, start: int, stop: int) -> ImuStream: ...
    def dt_median(self) -> float: ...


class TruthSource(Protocol):
    """What the filter reads of a truth stream: :class:`TruthStream`, or one stored in a file."""

    def __len__(self) -> int: ...
    def block(self, start: int, stop: int) -> TruthStream: ...
    def rows(self, index: NDArray) -> TruthStream: ...
    def span(self) -> tuple[float, float]: ...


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

    imu: ImuSource
    truth: TruthSource
    gnss: GnssStream
    baro: BaroStream
    telemetry: dict[str, NDArray] = field(default_factory=dict)
    metadata: dict[str, dict] = field(default_factory=dict)

    @property
    def duration(self) -> float:
        first, last = self.truth.span()
        return last - first
