"""The bundled flight ``il96.csv``: a synthetic IL-96-300 factory test flight out of Voronezh.

This is *not* a recording. It is a deterministic, documented flight plan (:data:`PLAN`) turned into
smooth motion and sampled like a 1 Hz flight-data recorder. ``python -m ingest.flightplan
[-o PATH]`` regenerates ``il96.csv`` byte for byte (no randomness; fixed decimal formatting).
One module over 600 lines because it is one generator: the plan table, its parser, the motion
and the sampling serve only that regeneration, and no other module imports its parts.

Airfield
--------
Voronezh-Pridacha, the airfield of the aircraft plant (VASO). All values are approximate and chosen
to be plausible, not surveyed: runway midpoint 51.652 N 39.256 E, runway 31/13 with true heading
306/126 deg, 2900 m long, field elevation 104 m above mean sea level, local geoid undulation +14 m,
hence a field height of 118 m above the WGS-84 ellipsoid. Take-off and landing are on runway 31.
Altitudes in the plan are in feet above mean sea level (flight levels are taken as ISA altitudes,
pressure and geometric altitude are not distinguished); ``alt_m`` in the CSV is the height above
the WGS-84 ellipsoid.

The flight plan
---------------
:data:`PLAN` is a table of segments, one per line, read top to bottom; each starts where the
previous ends. Columns:

``phase``
    Phase name (see :func:`phases`): stationary, taxi, takeoff, climb, heading_manoeuvre, turn,
    cruise, step, descent, approach, landing, taxi_in, stop.
``dur``
    Duration, s. ``~180`` marks one of the two *fitted* legs (downwind and base): the number is
    the nominal value, the generator adjusts both so that the touchdown falls on the runway
    centreline 420 m past the threshold.
``V``
    Horizontal true airspeed at the end of the segment, m/s (ground speed on the ground).
``alt``
    Altitude at the end of the segment, ft above mean sea level; ``GND`` on the runway or a
    taxiway (the field height).
``turn``
    Heading change, deg, positive to the right, started at the beginning of the segment (which must
    be long enough to hold it).
``bank``
    Bank limit of an airborne turn, deg. Ground turns use a fixed taxi turn rate.
``flap``
    Flap/slat setting at the end of the segment, 0 clean to 1 landing (it only shifts the angle of
    attack).

``.`` in ``V``, ``alt`` or ``flap`` means "still changing": the transition runs from the last
segment that gave a value to the next one that does, so a climb or a speed change may span
several segments without levelling off in between. The resulting timeline (fitted legs solved;
times in s from the start of the file) is::

    0      -   960  stationary         alignment on the apron, perfectly still (16 min)
    960    -  1400  taxi               stand, two turns on the taxiways (6-9 m/s), line-up on 31
    1400   -  1478  takeoff            brake release 1400, roll to 80 m/s, rotation to ~9 deg,
                                       lift-off 1438, initial climb (pitch up to ~15 deg)
    1478   -  1778  climb              right turn to 036 at 20 deg bank, flaps up, to 10 000 ft
    1778   -  2038  heading_manoeuvre  360 deg right orbit at 25 deg bank, level at 10 000 ft
    2038   -  2858  climb              to FL330, accelerating to 240 m/s
    2858   -  9342  turn, cruise, step right turn to 096; FL330 east; left to 006; step climb to
                                       FL350 at 5078-5238; left to 276; west; left to 186; south
    9342   - 10272  descent            FL350 to 2300 ft, 240 -> 140 m/s
    10272  - 10958  approach           right-hand pattern: downwind 126, base 216, final 306,
                                       3 deg glideslope at 75 m/s from 10801
    10958  - 11027  landing            flare, touchdown at 10971.6, derotation, roll-out
    11027  - 11322  taxi_in            turn-off, taxi back to a stand (three turns)
    11322  - 11422  stop               engines shut down, still; the file ends at 11421 s

:func:`phases`, :func:`segments` and :func:`events` give the exact times.

Motion model
------------
Every commanded quantity changes through the same smooth primitive: its *rate* rises along a
quintic smoothstep ``s(u) = 10u^3 - 15u^4 + 6u^5``, holds, and falls back along another, so the
quantity is C3 and its rate C2 -- no steps in acceleration, vertical acceleration, bank rate or
turn rate anywhere, including lift-off and touchdown.

* Speed ``V`` and altitude ``h`` are anchored channels as described above. Acceleration builds up
  in 5 s; vertical speed in 30 s (12 s after lift-off, 8 s in the flare).
* Heading ``psi`` is the integral of the turn rate: on the ground a taxi rate of 4 deg/s (3 s
  ramps); in the air a coordinated turn, ``tan(roll) = V * dpsi/dt / g`` with ``V`` the
  horizontal airspeed and ``g`` the standard gravity. Bank ramps in and out with a peak roll rate
  of 3 deg/s; the bank hold is solved so that each turn gives exactly its heading change (turns
  too short for the bank limit use a smaller bank).
* Pitch ``theta = fpa + alpha`` in the air, with the flight-path angle ``fpa = atan2(v_up, V)``
  and an angle of attack ``alpha = -2 deg + 87 400 deg (m/s)^2 / (V_EAS^2 + (20 m/s)^2) - 7.3 deg
  * flap`` (ISA troposphere density for ``V_EAS``): about 9 deg at rotation, 2.4-2.8 deg in
  cruise and 5.4 deg on the approach, so pitch is ~15 deg in the initial climb, 2.4 deg on the
  glideslope and 5.4 deg at touchdown. On the ground the nose attitude is 0.6 deg; rotation
  blends the two over 5 s starting 3 s before lift-off, derotation over 6 s starting 2 s after
  touchdown. Straight legs keep a constant heading with wings level, so Coriolis and transport
  rate leave a lateral specific force of up to ~0.03 m/s^2 there.
* Wind: a steady 15 m/s from 250 deg above 6000 m above the field, fading smoothly (smoothstep in
  height) to nothing below 800 m, so the pattern, the take-off and the landing are calm and the
  cruise flies with a crab angle (heading != track). Ground velocity = air velocity + wind.

Integration
-----------
Speed, height, bank, pitch and wind are closed-form functions of time, and so are their time
derivatives. Heading, latitude and longitude are integrated on a 10 Hz grid with the corrected
trapezoidal rule ``int_a^b f = (b-a)/2 (f_a + f_b) + (b-a)^2/12 (f'_a - f'_b)`` (exact for cubics,
fourth order), using the analytic derivatives; latitude enters its own rate through the meridian
radius, so it is iterated to a fixed point (5 passes, contraction ~3e-4). The WGS-84 rates are
those of :func:`fusion.earth.position_rate`. The recorded velocity is the analytic ground
velocity, the derivative of the integrated position (which a 100 Hz grid moves by < 0.2 mm).

The start point on the apron is solved so that the brake release falls 60 m past the threshold of
runway 31 on its centreline, and the two fitted legs so that the touchdown falls 420 m past it
(Newton iterations, closing to < 1e-5 m).

Output
------
1 Hz, one header row, columns :data:`COLUMNS`: time (s), latitude and longitude (deg), height
above the ellipsoid (m), ground velocity N/up/E (m/s), heading in [0, 360), pitch, roll (deg),
specific force on body axes X fwd / Y up / Z right (m/s^2) and absolute angular rate on body axes
(deg/s), the last two from :func:`ingest.kinematics.body_kinematics` with the analytic
``dv_n/dt`` and Euler-angle rates. Values are rounded like recorder words: 1e-7 deg, 0.1 m,
0.01 m/s, 0.01 deg, 0.001 m/s^2, 0.001 deg/s; there is no other noise.
"""

from __future__ import annotations

import argparse
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from foundation.units import FACTORS, FOOT, STANDARD_GRAVITY
from fusion import earth
from ingest.kinematics import body_kinematics

DEG = FACTORS["deg"]

# --- airfield (approximate, see the module docstring) ---------------------------------------
RUNWAY_MID_LAT_DEG = 51.652
RUNWAY_MID_LON_DEG = 39.256
FIELD_ELEVATION_M = 104.0  #: above mean sea level
GEOID_UNDULATION_M = 14.0  #: geoid above the ellipsoid, locally
FIELD_HEIGHT_M = FIELD_ELEVATION_M + GEOID_UNDULATION_M  #: above the WGS-84 ellipsoid
RUNWAY_HEADING_DEG = 306.0  #: runway 31, true
RUNWAY_LENGTH_M = 2900.0
BRAKE_RELEASE_FROM_THRESHOLD_M = 60.0
TOUCHDOWN_FROM_THRESHOLD_M = 420.0

# --- motion model ----------------------------------------------------------------------------
SPEED_RAMP_S = 5.0  #: build-up time of an acceleration
VS_RAMP_S = 30.0  #: build-up time of a vertical speed (peak 0.06 g for 10 m/s)
LIFTOFF_VS_RAMP_S = 12.0
FLARE_VS_RAMP_S = 8.0  #: the flare starts ~16 m above the runway on a 3 deg slope
FLAP_RAMP_S = 5.0
TAXI_TURN_RATE_DPS = 4.0
TAXI_TURN_RAMP_S = 3.0
ROLL_RATE_DPS = 3.0  #: peak roll rate while rolling into or out of a turn
ROTATION_LEAD_S = 3.0  #: rotation starts this long before lift-off...
ROTATION_S = 5.0  #: ...and lasts this long (peak pitch rate ~3 deg/s)
DEROTATION_DELAY_S = 2.0  #: nose-wheel lowering starts this long after touchdown...
DEROTATION_S = 6.0
GROUND_PITCH_DEG = 0.6  #: nose attitude standing on the gear
ALPHA0_DEG = -2.0
ALPHA_Q_DEG = 87_400.0  #: deg (m/s)^2; alpha ~ 1/V_EAS^2 is lift at constant weight
ALPHA_V_FLOOR_MPS = 20.0  #: keeps alpha finite at rest (where it is not used)
FLAP_ALPHA_DEG = 7.3  #: alpha reduction with landing flaps
WIND_FROM_DEG = 250.0
WIND_SPEED_MPS = 15.0
WIND_BASE_AGL_M = 800.0  #: calm below this height above the field
WIND_FULL_AGL_M = 6000.0
ISA_LAPSE_M = 2.25577e-5  #: L / T0, 1/m
ISA_DENSITY_EXPONENT = 4.255876  #: g M / (R L) - 1

# --- integration and output ------------------------------------------------------------------
STEPS_PER_SECOND = 10  #: the dense grid (0.1 mm from a 100 Hz one; 1 Hz would be metres off)
CLOSURE_TOL_M = 1e-5

COLUMNS = (
    "time_s",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "vn_mps",
    "vu_mps",
    "ve_mps",
    "heading_deg",
    "pitch_deg",
    "roll_deg",
    "fx_mps2",
    "fy_mps2",
    "fz_mps2",
    "wx_dps",
    "wy_dps",
    "wz_dps",
)
#: decimals written per column: the recorder's resolution
DECIMALS = (0, 7, 7, 1, 2, 2, 2, 2, 2, 2, 3, 3, 3, 3, 3, 3)

# fmt: off
PLAN = """
phase             | segment                          |  dur |   V |   alt | turn | bank | flap
stationary        | alignment on the factory apron   |  960 |   0 |   GND |    . |    . |    0
taxi              | break-away from the stand        |   25 |   8 |   GND |    . |    . |    0
taxi              | out to the parallel taxiway      |   20 |   6 |   GND |    . |    . |    0
taxi              | right turn onto the taxiway      |   30 |   6 |   GND |  +90 |    . |    0
taxi              | speed up, take-off flaps         |   15 |   9 |   GND |    . |    . | 0.25
taxi              | parallel taxiway south-east      |  150 |   9 |   GND |    . |    . | 0.25
taxi              | slow down                        |   15 |   6 |   GND |    . |    . | 0.25
taxi              | left turn to the holding point   |   30 |   6 |   GND |  -90 |    . | 0.25
taxi              | stop at the holding point        |   20 |   0 |   GND |    . |    . | 0.25
taxi              | hold short, checks               |   40 |   0 |   GND |    . |    . | 0.25
taxi              | enter the runway                 |   20 |   5 |   GND |    . |    . | 0.25
taxi              | left turn, line up on 31         |   30 |   5 |   GND |  -90 |    . | 0.25
taxi              | stop on the centreline           |   15 |   0 |   GND |    . |    . | 0.25
taxi              | line-up hold                     |   30 |   0 |   GND |    . |    . | 0.25
takeoff           | take-off roll, rotation          |   38 |  80 |   GND |    . |    . | 0.25
takeoff           | lift-off, initial climb          |   40 |  88 |     . |    . |    . | 0.25
climb             | right turn to 036, flaps up      |  100 | 130 |     . |  +90 |   20 |    0
climb             | climb to 10 000 ft               |  200 | 150 | 10000 |    . |    . |    0
heading_manoeuvre | level, 360 deg right orbit       |  260 | 150 | 10000 | +360 |   25 |    0
climb             | climb, accelerate                |  400 | 200 |     . |    . |    . |    0
climb             | climb to FL330                   |  420 | 240 | 33000 |    . |    . |    0
turn              | top of climb, right turn to 096  |  120 | 240 | 33000 |  +60 |   25 |    0
cruise            | cruise FL330 east                | 1500 | 240 | 33000 |    . |    . |    0
turn              | left turn to 006                 |  150 | 240 | 33000 |  -90 |   25 |    0
cruise            | cruise FL330 north               |  450 | 240 | 33000 |    . |    . |    0
step              | step climb to FL350              |  160 | 240 | 35000 |    . |    . |    0
cruise            | cruise FL350 north               |  400 | 240 | 35000 |    . |    . |    0
turn              | left turn to 276                 |  150 | 240 | 35000 |  -90 |   25 |    0
cruise            | cruise FL350 west                | 2201 | 240 | 35000 |    . |    . |    0
turn              | left turn to 186                 |  150 | 240 | 35000 |  -90 |   25 |    0
cruise            | cruise FL350 south               | 1203 | 240 | 35000 |    . |    . |    0
descent           | descent at idle                  |  500 | 200 |     . |    . |    . |    0
descent           | descent below FL100              |  430 | 140 |  2300 |    . |    . |    0
approach          | level at 2300 ft, slow down      |   60 | 120 |  2300 |    . |    . | 0.25
approach          | left turn to downwind 126        |   90 | 110 |  2300 |  -60 |   25 |  0.5
approach          | downwind leg                     | ~180 | 110 |  2300 |    . |    . |  0.5
approach          | right turn to base 216           |   60 |  90 |  2300 |  +90 |   25 | 0.75
approach          | base leg                         |  ~60 |  90 |  2300 |    . |    . | 0.75
approach          | right turn to final 306          |   60 |  80 |  2300 |  +90 |   25 | 0.75
approach          | final, gear down, full flaps     |   40 |  75 |  2300 |    . |    . |    1
approach          | 3 deg glideslope                 |  157 |  75 |     . |    . |    . |    1
landing           | flare and touchdown              |   14 |  75 |   GND |    . |    . |    1
landing           | roll-out, braking                |   40 |  15 |   GND |    . |    . |    1
landing           | slow to taxi speed               |   15 |   8 |   GND |    . |    . |    1
taxi_in           | left turn off the runway         |   30 |   6 |   GND |  -90 |    . |    .
taxi_in           | connector                        |   20 |   8 |   GND |    . |    . |    0
taxi_in           | left turn onto the taxiway       |   30 |   6 |   GND |  -90 |    . |    0
taxi_in           | parallel taxiway back            |  150 |   9 |   GND |    . |    . |    0
taxi_in           | slow down                        |   15 |   6 |   GND |    . |    . |    0
taxi_in           | right turn onto the stand        |   30 |   6 |   GND |  +90 |    . |    0
taxi_in           | stop on the stand                |   20 |   0 |   GND |    . |    . |    0
stop              | engines shut down                |  100 |   0 |   GND |    . |    . |    0
"""
# fmt: on


@dataclass(frozen=True)
class Segment:
    """One row of :data:`PLAN`, in SI units (``None``: still changing at the segment end)."""

    phase: str
    label: str
    duration: float  #: s; the nominal value for a fitted leg
    fitted: bool
    speed: float | None  #: m/s
    height: float | None  #: m above the ellipsoid
    ground: bool  #: ``alt`` is GND
    turn: float  #: rad, positive right
    bank: float | None  #: rad
    flap: float | None


def _parse_plan(text: str) -> tuple[Segment, ...]:
    rows = [line for line in text.strip().splitlines()[1:] if line.strip()]
    out = []
    for line in rows:
        phase, label, dur, v, alt, turn, bank, flap = (c.strip() for c in line.split("|"))

        def num(s: str) -> float | None:
            return None if s == "." else float(s)

        ground = alt == "GND"
        if ground:
            height = FIELD_HEIGHT_M
        elif alt == ".":
            height = None
        else:
            height = float(alt) * FOOT + GEOID_UNDULATION_M
        out.append(
            Segment(
                phase=phase,
                label=label,
                duration=float(dur.lstrip("~")),
                fitted=dur.startswith("~"),
                speed=num(v),
                height=height,
                ground=ground,
                turn=(num(turn) or 0.0) * DEG,
                bank=None if bank == "." else float(bank) * DEG,
                flap=num(flap),
            )
        )
    return tuple(out)


SEGMENTS: tuple[Segment, ...] = _parse_plan(PLAN)


# --- the smooth primitive --------------------------------------------------------------------


def _s(u: NDArray) -> NDArray:
    """Quintic smoothstep on [0, 1], 0 before and 1 after (C2)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _ds(u: NDArray) -> NDArray:
    u = np.clip(u, 0.0, 1.0)
    return 30.0 * u * u * (1.0 - u) ** 2


def _int_s(u: NDArray) -> NDArray:
    """Integral of :func:`_s` from 0 to u."""
    v = np.clip(u, 0.0, 1.0)
    return np.where(u < 1.0, v**4 * (2.5 + v * (-3.0 + v)), u - 0.5)


@dataclass(frozen=True)
class _Ramp:
    """A rate ``r`` that rises over ``t_in`` from ``t_a``, holds, and falls over ``t_out`` to 0 at
    ``t_b``; the quantity it drives changes by :attr:`delta` over [t_a, t_b]."""

    t_a: float
    t_b: float
    t_in: float
    t_out: float
    r: float

    @property
    def delta(self) -> float:
        return self.r * (self.t_b - self.t_a - 0.5 * (self.t_in + self.t_out))


@dataclass(frozen=True)
class _Channel:
    """``q0`` plus a sum of ramps, evaluated with its first two time derivatives."""

    q0: float
    ramps: tuple[_Ramp, ...]

    def window(self, t_a: float, t_b: float) -> _Channel:
        """The same channel restricted to [t_a, t_b] (cheaper to evaluate there)."""
        done = sum(r.delta for r in self.ramps if r.t_b <= t_a)
        return _Channel(self.q0 + done, tuple(r for r in self.ramps if r.t_b > t_a and r.t_a < t_b))

    def eval(self, t: NDArray) -> tuple[NDArray, NDArray, NDArray]:
        """(q, dq/dt, d2q/dt2) at the sorted times ``t`` (1-D, s)."""
        q = np.full(t.shape, self.q0)
        dq = np.zeros(t.shape)
        ddq = np.zeros(t.shape)
        for rp in self.ramps:
            # each ramp only touches its own interval: slicing keeps the cost O(N) per ramp
            i0 = int(np.searchsorted(t, rp.t_a, "right"))
            i1 = int(np.searchsorted(t, rp.t_b, "left"))
            tt = t[i0:i1]
            u1 = (tt - rp.t_a) / rp.t_in
            u2 = (tt - rp.t_b + rp.t_out) / rp.t_out
            q[i0:i1] += rp.r * (rp.t_in * _int_s(u1) - rp.t_out * _int_s(u2))
            dq[i0:i1] += rp.r * (_s(u1) - _s(u2))
            ddq[i0:i1] += rp.r * (_ds(u1) / rp.t_in - _ds(u2) / rp.t_out)
            q[i1:] += rp.delta
        return q, dq, ddq


def _ramp_between(
    t_a: float, t_b: float, q_a: float, q_b: float, t_in: float, t_out: float
) -> _Ramp:
    if t_in + t_out > t_b - t_a:  # short transition: shrink both ramps, no hold
        k = (t_b - t_a) / (t_in + t_out)
        t_in, t_out = k * t_in, k * t_out
    return _Ramp(t_a, t_b, t_in, t_out, (q_b - q_a) / (t_b - t_a - 0.5 * (t_in + t_out)))


def _anchored(
    ends: NDArray, values: list[float | None], ramp: float
) -> tuple[_Channel, list[tuple[float, float]]]:
    """Channel through (0, values[0]) and every (ends[i], values[i]) given; also the anchors."""
    if values[0] is None:
        raise ValueError("the first segment must give every anchored value")
    anchors = [(0.0, values[0])] + [
        (e, v) for e, v in zip(ends, values, strict=True) if v is not None
    ]
    ramps = []
    for (t_a, q_a), (t_b, q_b) in zip(anchors[:-1], anchors[1:], strict=True):
        if q_b != q_a:
            ramps.append(_ramp_between(t_a, t_b, q_a, q_b, ramp, ramp))
    return _Channel(values[0], tuple(ramps)), anchors


# --- building the motion from the plan -------------------------------------------------------


@dataclass(frozen=True)
class _Motion:
    starts: NDArray
    ends: NDArray
    speed: _Channel  #: horizontal airspeed, m/s
    height: _Channel  #: m above the ellipsoid
    flap: _Channel
    bank: _Channel  #: rate-level: the bank angle is its dq, rad
    yaw: _Channel  #: rate-level: the ground turn rate is its dq, rad/s
    psi0: float
    t_brake: float
    t_liftoff: float
    t_touchdown: float

    @property
    def t_end(self) -> float:
        return float(self.ends[-1])


_GL_X, _GL_W = np.polynomial.legendre.leggauss(32)


def _turn_angle(speed: _Channel, ramp: _Ramp) -> float:
    """Heading change of a coordinated turn with the bank profile ``ramp``, rad (unsigned)."""
    total = 0.0
    t1, t2 = ramp.t_a + ramp.t_in, ramp.t_b - ramp.t_out
    bank = _Channel(0.0, (ramp,))
    for a, b in ((ramp.t_a, t1), (t1, t2), (t2, ramp.t_b)):
        if b <= a:
            continue
        tt = a + 0.5 * (b - a) * (_GL_X + 1.0)
        _, phi, _ = bank.eval(tt)
        v = speed.eval(tt)[0]
        total += 0.5 * (b - a) * float(np.sum(_GL_W * STANDARD_GRAVITY * np.tan(np.abs(phi)) / v))
    return total


def _air_turn(speed: _Channel, t0: float, t_max: float, dpsi: float, bank_max: float) -> _Ramp:
    """Bank profile turning by ``dpsi`` from ``t0``, done by ``t_max``: hold solved for."""
    sign = math.copysign(1.0, dpsi)
    roll_rate = ROLL_RATE_DPS * DEG
    speed = speed.window(t0, t_max)

    def profile(bank: float, hold: float) -> _Ramp:
        # the smoothstep's peak slope is 1.875: that sets the ramp time for the roll-rate limit
        tr = 1.875 * bank / roll_rate
        return _Ramp(t0, t0 + 2.0 * tr + hold, tr, tr, sign * bank)

    target = abs(dpsi)
    if _turn_angle(speed, profile(bank_max, 0.0)) >= target:
        bank = brentq(
            lambda b: _turn_angle(speed, profile(b, 0.0)) - target, 1e-4, bank_max, xtol=1e-14
        )
        return profile(bank, 0.0)
    hold_max = t_max - t0 - 2.0 * 1.875 * bank_max / roll_rate
    if hold_max <= 0.0 or _turn_angle(speed, profile(bank_max, hold_max)) < target:
        raise ValueError(f"turn of {np.degrees(dpsi):.0f} deg at t={t0:.0f} s does not fit")
    hold = brentq(
        lambda h: _turn_angle(speed, profile(bank_max, h)) - target, 0.0, hold_max, xtol=1e-12
    )
    return profile(bank_max, hold)


def _ground_turn(t0: float, t_max: float, dpsi: float) -> _Ramp:
    rate = min(TAXI_TURN_RATE_DPS * DEG, abs(dpsi) / TAXI_TURN_RAMP_S)
    dur = abs(dpsi) / rate + TAXI_TURN_RAMP_S
    if t0 + dur > t_max:
        raise ValueError(f"ground turn at t={t0:.0f} s does not fit its segment")
    return _Ramp(t0, t0 + dur, TAXI_TURN_RAMP_S, TAXI_TURN_RAMP_S, math.copysign(rate, dpsi))


def _build(segments: tuple[Segment, ...]) -> _Motion:
    durations = np.array([s.duration for s in segments])
    ends = np.cumsum(durations)
    starts = ends - durations

    speed, _ = _anchored(ends, [s.speed for s in segments], SPEED_RAMP_S)
    flap, _ = _anchored(ends, [s.flap for s in segments], FLAP_RAMP_S)

    # Height: like the others, but lift-off and flare have their own vertical-speed ramps.
    hvals = [s.height for s in segments]
    _, anchors = _anchored(ends, hvals, VS_RAMP_S)
    on_ground = [True] + [s.ground for s in segments if s.height is not None]
    ramps, liftoffs, touchdowns = [], [], []
    for i in range(len(anchors) - 1):
        (t_a, q_a), (t_b, q_b) = anchors[i], anchors[i + 1]
        if on_ground[i] and not on_ground[i + 1]:
            liftoffs.append(t_a)
        if on_ground[i + 1] and not on_ground[i]:
            touchdowns.append(t_b)
        if q_b != q_a:
            t_in = LIFTOFF_VS_RAMP_S if on_ground[i] else VS_RAMP_S
            t_out = FLARE_VS_RAMP_S if on_ground[i + 1] else VS_RAMP_S
            ramps.append(_ramp_between(t_a, t_b, q_a, q_b, t_in, t_out))
    if len(liftoffs) != 1 or len(touchdowns) != 1:
        raise ValueError("the plan must contain exactly one flight")
    height = _Channel(FIELD_HEIGHT_M, tuple(ramps))
    t_lo, t_td = liftoffs[0], touchdowns[0]
    i_roll = int(np.searchsorted(ends, t_lo, "left"))
    t_brake = float(starts[i_roll])

    banks, yaws = [], []
    for seg, t0, t1 in zip(segments, starts, ends, strict=True):
        if seg.turn == 0.0:
            continue
        if t_lo <= t0 and t1 <= t_td:
            if seg.bank is None:
                raise ValueError(f"airborne turn without a bank limit: {seg.label}")
            banks.append(_air_turn(speed, float(t0), float(t1), seg.turn, seg.bank))
        elif t1 <= t_lo or t0 >= t_td:
            yaws.append(_ground_turn(float(t0), float(t1), seg.turn))
        else:
            raise ValueError(f"a turn may not straddle lift-off or touchdown: {seg.label}")

    turned_on_ground = sum(s.turn for s, t1 in zip(segments, ends, strict=True) if t1 <= t_brake)
    return _Motion(
        starts=starts,
        ends=ends,
        speed=speed,
        height=height,
        flap=flap,
        bank=_Channel(0.0, tuple(banks)),
        yaw=_Channel(0.0, tuple(yaws)),
        psi0=RUNWAY_HEADING_DEG * DEG - turned_on_ground,
        t_brake=t_brake,
        t_liftoff=t_lo,
        t_touchdown=t_td,
    )


# --- closed-form kinematics ------------------------------------------------------------------


def _density_ratio(h_msl: NDArray) -> tuple[NDArray, NDArray]:
    """ISA troposphere rho/rho0 and its height derivative (1/m)."""
    base = 1.0 - ISA_LAPSE_M * h_msl
    return base**ISA_DENSITY_EXPONENT, (
        -ISA_DENSITY_EXPONENT * ISA_LAPSE_M * base ** (ISA_DENSITY_EXPONENT - 1.0)
    )


def _closed_form(m: _Motion, t: NDArray) -> dict[str, NDArray]:
    """Everything that does not need integrating, with its time derivative, at sorted ``t``."""
    v, dv, _ = m.speed.eval(t)
    h, vu, dvu = m.height.eval(t)
    flap, dflap, _ = m.flap.eval(t)
    _, bank, dbank = m.bank.eval(t)
    _, yaw, dyaw = m.yaw.eval(t)

    # bank is nonzero only in the air (V >= 75 m/s): the floor only avoids 0/0 at rest
    vs = np.maximum(v, 1.0)
    tb = np.tan(bank)
    psi_dot = yaw + STANDARD_GRAVITY * tb / vs
    psi_ddot = dyaw + STANDARD_GRAVITY * (dbank * (1.0 + tb * tb) / vs - tb * dv / vs**2)

    # wind from a smoothstep in height above the field: calm on the ground and in the pattern
    span = WIND_FULL_AGL_M - WIND_BASE_AGL_M
    u = (h - FIELD_HEIGHT_M - WIND_BASE_AGL_M) / span
    ws = WIND_SPEED_MPS * _s(u)
    dws = WIND_SPEED_MPS * _ds(u) / span * vu
    # the wind blows *from* WIND_FROM_DEG
    cw, sw = -math.cos(WIND_FROM_DEG * DEG), -math.sin(WIND_FROM_DEG * DEG)

    # pitch = flight-path angle + angle of attack in the air, the nose attitude on the gear
    v2 = v * v + vu * vu
    fpa = np.arctan2(vu, v)
    dfpa = (dvu * v - vu * dv) / np.maximum(v2, 1e-9)
    sigma, dsigma_dh = _density_ratio(h - GEOID_UNDULATION_M)
    veas2 = v2 * sigma
    dveas2 = 2.0 * (v * dv + vu * dvu) * sigma + v2 * dsigma_dh * vu
    den = veas2 + ALPHA_V_FLOOR_MPS**2
    alpha = (ALPHA0_DEG + ALPHA_Q_DEG / den - FLAP_ALPHA_DEG * flap) * DEG
    dalpha = (-ALPHA_Q_DEG * dveas2 / den**2 - FLAP_ALPHA_DEG * dflap) * DEG
    w_air, dw_air = _airborne_weight(m, t)
    ground = GROUND_PITCH_DEG * DEG
    theta = fpa + w_air * alpha + (1.0 - w_air) * ground
    dtheta = dfpa + dw_air * (alpha - ground) + w_air * dalpha

    return {
        "v": v,
        "dv": dv,
        "h": h,
        "vu": vu,
        "dvu": dvu,
        "bank": bank,
        "dbank": dbank,
        "psi_dot": psi_dot,
        "psi_ddot": psi_ddot,
        "wn": ws * cw,
        "we": ws * sw,
        "dwn": dws * cw,
        "dwe": dws * sw,
        "theta": theta,
        "dtheta": dtheta,
    }


def _airborne_weight(m: _Motion, t: NDArray) -> tuple[NDArray, NDArray]:
    """0 on the gear, 1 flying: blends the nose attitude into fpa + alpha at rotation."""
    u1 = (t - m.t_liftoff + ROTATION_LEAD_S) / ROTATION_S
    u2 = (t - m.t_touchdown - DEROTATION_DELAY_S) / DEROTATION_S
    return _s(u1) - _s(u2), _ds(u1) / ROTATION_S - _ds(u2) / DEROTATION_S


def _cumulative(t: NDArray, f: NDArray, df: NDArray) -> NDArray:
    """Corrected trapezoidal rule, integral of f from t[0] to each t (fourth order)."""
    h = np.diff(t)
    steps = 0.5 * h * (f[:-1] + f[1:]) + h * h / 12.0 * (df[:-1] - df[1:])
    return np.concatenate([[0.0], np.cumsum(steps)])


def _trajectory(m: _Motion, lat0: float, lon0: float, steps_per_second: int) -> dict[str, NDArray]:
    n = int(math.floor(m.t_end * steps_per_second)) + 1
    t = np.arange(n) / steps_per_second  # integer seconds land exactly on the grid
    c = _closed_form(m, t)
    psi = m.psi0 + _cumulative(t, c["psi_dot"], c["psi_ddot"])
    cp, sp = np.cos(psi), np.sin(psi)
    v, h, vu = c["v"], c["h"], c["vu"]
    vn = v * cp + c["wn"]
    ve = v * sp + c["we"]
    dvn = c["dv"] * cp - v * sp * c["psi_dot"] + c["dwn"]
    dve = c["dv"] * sp + v * cp * c["psi_dot"] + c["dwe"]

    # latitude feeds back into its own rate through M(lat): iterate to the fixed point
    lat = np.full(n, lat0)
    for _ in range(10):
        mm, _ = earth.principal_radii(lat)
        dm, _ = earth.principal_radii_derivative(lat)
        lat_dot = earth.position_rate(lat, h, np.stack([vn, vu, ve], axis=-1))[..., 1]
        dlat_dot = dvn / (mm + h) - vn * (dm * lat_dot + vu) / (mm + h) ** 2
        new = lat0 + _cumulative(t, lat_dot, dlat_dot)
        change = float(np.max(np.abs(new - lat)))
        lat = new
        if change < 1e-14:
            break
    rates = earth.position_rate(lat, h, np.stack([vn, vu, ve], axis=-1))
    lat_dot, lon_dot = rates[..., 1], rates[..., 0]
    mm, nn = earth.principal_radii(lat)
    _, dn = earth.principal_radii_derivative(lat)
    r = (nn + h) * np.cos(lat)
    dr = (dn * lat_dot + vu) * np.cos(lat) - (nn + h) * np.sin(lat) * lat_dot
    dlon_dot = dve / r - ve * dr / r**2
    lon = lon0 + _cumulative(t, lon_dot, dlon_dot)
    return {
        "t": t,
        "lat": lat,
        "lon": lon,
        "h": h,
        "lat_dot": lat_dot,
        "lon_dot": lon_dot,
        "v_n": np.stack([vn, vu, ve], axis=-1),
        "vdot_n": np.stack([dvn, c["dvu"], dve], axis=-1),
        "euler": np.stack([psi, c["theta"], c["bank"]], axis=-1),
        "euler_rate": np.stack([c["psi_dot"], c["dtheta"], c["dbank"]], axis=-1),
    }


def _position_at(tr: dict[str, NDArray], t: float) -> tuple[float, float]:
    """Latitude and longitude (rad) at any time: cubic Hermite between grid points."""
    k = min(int(np.searchsorted(tr["t"], t, "right")) - 1, len(tr["t"]) - 2)
    t0, t1 = tr["t"][k], tr["t"][k + 1]
    dt = t1 - t0
    x = (t - t0) / dt
    h00, h10 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x
    h01, h11 = -2 * x**3 + 3 * x**2, x**3 - x**2

    def herm(y: NDArray, dy: NDArray) -> float:
        return float(h00 * y[k] + h10 * dt * dy[k] + h01 * y[k + 1] + h11 * dt * dy[k + 1])

    return herm(tr["lat"], tr["lat_dot"]), herm(tr["lon"], tr["lon_dot"])


def _runway_point(distance: float) -> tuple[float, float]:
    """Point on the runway-31 centreline ``distance`` m past its threshold, (lat, lon) rad."""
    lat, lon = RUNWAY_MID_LAT_DEG * DEG, RUNWAY_MID_LON_DEG * DEG
    along = distance - 0.5 * RUNWAY_LENGTH_M
    mm, nn = earth.principal_radii(lat)
    psi = RUNWAY_HEADING_DEG * DEG
    return (
        lat + along * math.cos(psi) / (mm + FIELD_HEIGHT_M),
        lon + along * math.sin(psi) / ((nn + FIELD_HEIGHT_M) * math.cos(lat)),
    )


def _offset_m(p: tuple[float, float], target: tuple[float, float]) -> NDArray:
    """(north, east) metres from ``target`` to ``p``."""
    mm, nn = earth.principal_radii(target[0])
    return np.array(
        [
            (p[0] - target[0]) * (mm + FIELD_HEIGHT_M),
            (p[1] - target[1]) * (nn + FIELD_HEIGHT_M) * math.cos(target[0]),
        ]
    )


@dataclass(frozen=True)
class _Solution:
    segments: tuple[Segment, ...]
    motion: _Motion
    lat0: float
    lon0: float
    closure_m: float  #: worst of the brake-release and touchdown misses


@functools.cache
def _solve() -> _Solution:
    """Fit the start point and the two fitted legs to the runway."""
    segs = list(SEGMENTS)
    fit = [i for i, s in enumerate(segs) if s.fitted]
    if len(fit) != 2:
        raise ValueError("the plan must have exactly two fitted legs")
    brake_target = _runway_point(BRAKE_RELEASE_FROM_THRESHOLD_M)
    td_target = _runway_point(TOUCHDOWN_FROM_THRESHOLD_M)
    lat0, lon0 = brake_target
    for _ in range(12):
        m = _build(tuple(segs))
        tr = _trajectory(m, lat0, lon0, STEPS_PER_SECOND)
        e_brake = _offset_m(_position_at(tr, m.t_brake), brake_target)
        e_td = _offset_m(_position_at(tr, m.t_touchdown), td_target)
        miss = max(float(np.hypot(*e_brake)), float(np.hypot(*e_td)))
        if miss < CLOSURE_TOL_M:
            return _Solution(tuple(segs), m, lat0, lon0, miss)
        # Moving the start moves the whole ground track; lengthening a fitted leg moves
        # everything after it by that leg's ground velocity (constant: level, calm, steady).
        mm, nn = earth.principal_radii(lat0)
        lat0 -= e_brake[0] / (mm + FIELD_HEIGHT_M)
        lon0 -= e_brake[1] / ((nn + FIELD_HEIGHT_M) * math.cos(lat0))
        jac = np.empty((2, 2))
        for j, i in enumerate(fit):
            k = int(np.searchsorted(tr["t"], m.ends[i], "right")) - 1
            jac[:, j] = tr["v_n"][k, [0, 2]]
        step = np.linalg.solve(jac, -(e_td - e_brake))
        for j, i in enumerate(fit):
            segs[i] = replace(segs[i], duration=segs[i].duration + float(step[j]))
            if segs[i].duration <= 0.0:
                raise ValueError(f"fitted leg {segs[i].label!r} came out negative")
    raise RuntimeError(f"runway closure did not converge (miss {miss:.3g} m)")


# --- public interface ------------------------------------------------------------------------


def segments() -> list[tuple[str, str, float, float]]:
    """Every plan segment with its solved times.

    Returns
    -------
    list of (phase, label, t_start, t_end), times in s from the start of the file
    """
    sol = _solve()
    return [
        (s.phase, s.label, float(a), float(b))
        for s, a, b in zip(sol.segments, sol.motion.starts, sol.motion.ends, strict=True)
    ]


def phases() -> list[tuple[str, float, float]]:
    """The flight's phases: runs of consecutive segments with the same phase name.

    Returns
    -------
    list of (name, t_start, t_end), s from the start of the file, contiguous, in order. Names:
    'stationary', 'taxi', 'takeoff', 'climb', 'heading_manoeuvre', 'turn', 'cruise', 'step',
    'descent', 'approach', 'landing', 'taxi_in', 'stop'; most occur more than once.
    """
    out: list[tuple[str, float, float]] = []
    for phase, _, a, b in segments():
        if out and out[-1][0] == phase:
            out[-1] = (phase, out[-1][1], b)
        else:
            out.append((phase, a, b))
    return out


def events() -> dict[str, float]:
    """Key instants, s from the start of the file.

    Returns
    -------
    dict with 'brake_release', 'liftoff', 'touchdown' and 'end' (the last plan instant; the file
    ends at its whole second)
    """
    m = _solve().motion
    return {
        "brake_release": float(m.t_brake),
        "liftoff": float(m.t_liftoff),
        "touchdown": float(m.t_touchdown),
        "end": float(m.t_end),
    }


def flight() -> dict[str, NDArray]:
    """The 1 Hz recorder table, unrounded.

    Returns
    -------
    dict of :data:`COLUMNS` to (T,) float arrays in the column units (deg, m, m/s, m/s^2, deg/s),
    heading in [0, 360)
    """
    sol = _solve()
    tr = _trajectory(sol.motion, sol.lat0, sol.lon0, STEPS_PER_SECOND)
    idx = np.arange(0, len(tr["t"]), STEPS_PER_SECOND)
    f_b, w_b = body_kinematics(
        tr["lat"][idx],
        tr["h"][idx],
        tr["v_n"][idx],
        tr["vdot_n"][idx],
        tr["euler"][idx],
        tr["euler_rate"][idx],
    )
    eul = np.degrees(tr["euler"][idx])
    cols = [
        tr["t"][idx],
        np.degrees(tr["lat"][idx]),
        np.degrees(tr["lon"][idx]),
        tr["h"][idx],
        *tr["v_n"][idx].T,
        np.mod(eul[:, 0], 360.0),
        eul[:, 1],
        eul[:, 2],
        *f_b.T,
        *np.degrees(w_b).T,
    ]
    return dict(zip(COLUMNS, cols, strict=True))


def _format(x: NDArray, decimals: int) -> list[str]:
    # round through integers so the text is a pure function of the value (no "-0.00")
    n = np.rint(np.asarray(x) * 10.0**decimals).astype(np.int64)
    if decimals == 0:
        return [str(int(k)) for k in n]
    return [f"{k / 10.0**decimals:.{decimals}f}" for k in n.tolist()]


def recorder_table() -> dict[str, NDArray]:
    """:func:`flight` rounded to the recorder resolution :data:`DECIMALS` (what the CSV holds)."""
    out = {}
    for (name, x), d in zip(flight().items(), DECIMALS, strict=True):
        q = np.rint(x * 10.0**d) / 10.0**d
        if name == "heading_deg":
            q = np.mod(q, 360.0)  # 359.996 rounds to 360.00: wrap again
        out[name] = q + 0.0
    return out


def csv_text() -> str:
    """The full text of ``il96.csv``."""
    table = recorder_table()
    cols = [_format(table[name], d) for name, d in zip(COLUMNS, DECIMALS, strict=True)]
    lines = [",".join(COLUMNS)] + [",".join(row) for row in zip(*cols, strict=True)]
    return "\n".join(lines) + "\n"


def write_csv(path: str | Path) -> Path:
    """Write ``il96.csv`` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(csv_text(), encoding="ascii", newline="\n")
    return path


def default_path() -> Path:
    """``il96.csv`` at the repository root."""
    return Path(__file__).resolve().parents[1] / "il96.csv"


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m ingest.flightplan [-o PATH]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(default_path()), help="CSV to write")
    args = parser.parse_args(argv)
    path = write_csv(args.output)
    ev = events()
    print(
        f"wrote {path} ({path.stat().st_size} bytes); lift-off {ev['liftoff']:.1f} s, "
        f"touchdown {ev['touchdown']:.1f} s, end {ev['end']:.1f} s; "
        f"runway closure {_solve().closure_m:.1e} m"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
