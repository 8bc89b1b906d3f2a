"""The method's nine test motions (section 5), as 1 Hz telemetry samples.

Each generator returns :class:`MotionSamples` ``(t, lat, lon, h, euler, v_n)``, which unpacks
straight into :func:`ingest.trajectory.fit_trajectory`::

    traj = fit_trajectory(*motion("turn"))

One module over 600 lines because it is one thing, the method's set of nine motions: they share
the smoothstep, the stand and flight defaults and the position integration below, and callers
take them through :func:`motion`, :func:`motion_spec` and :data:`MOTIONS`.

The motions, in the method's order (:data:`MOTIONS`):

1. ``stationary``       unit at rest, small pitch and roll;
2. ``psi_rotation``     unit on a stand turned in heading, small pitch and roll;
3. ``theta_rotation``   unit on a stand tilted in pitch, small roll;
4. ``gamma_rotation``   unit on a stand tilted in roll, small pitch;
5. ``straight``         uniform straight level flight;
6. ``accelerated``      straight level flight, uniformly accelerated;
7. ``turn``             coordinated turn in heading, small pitch and roll outside the turn;
8. ``climb``            straight climb between two levels;
9. ``roll_manoeuvre``   straight level flight with roll to either side and back.

Motions 1-4 are of the unit on a stand: zero velocity, fixed position. Every commanded angle,
speed or rate changes along the quintic smoothstep ``s(u) = 10u^3 - 15u^4 + 6u^5`` (its value,
slope and curvature are continuous), so angular rate and specific force have no steps. Commanded
quantities are closed-form functions of time; the position is integrated from the velocity on the
WGS-84 ellipsoid (:func:`fusion.earth.position_rate`) with fourth-order Runge-Kutta on a dense
grid, so the samples are consistent to far below the fit's noise. The flight motions fly a rhumb
line (constant heading), with heading equal to track (no wind, no sideslip) and pitch equal to
the flight-path angle plus a level-flight angle of attack.

Every generator takes keyword parameters with documented defaults, so other studies (e.g. the
observability study, the sensitivity study at several headings) can vary the motion without
new code: ``motion("stationary", heading_deg=45.0)``.

Margins
-------
The smoothing spline of :func:`ingest.trajectory.fit_trajectory` penalises third differences of
its coefficients, and near the clamped ends of the span (repeated knots) a *linear* trend has
non-zero third differences: a record that starts or ends in motion is bent over its first and
last ~10 samples (at 230 m/s: 0.5 m/s of velocity error and ~8 m/s^2 of spurious specific
force at the very ends). Records that start and end at rest are not affected. The generators
therefore take ``margin_s``: the samples then run from ``-margin_s`` to ``duration_s +
margin_s``, continuing the steady motion before and after, while the manoeuvres keep their
timing on [0, ``duration_s``]; use the trajectory on that interval only.
:data:`EDGE_MARGIN_S` is enough for the flight motions (residual specific-force distortion
~2e-5 m/s^2).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from fusion.rotation import wrap_pi

# --- defaults -----------------------------------------------------------------------------------

#: the project's home airfield (Voronezh-Pridacha, see :mod:`ingest.flightplan`)
DEFAULT_LAT_DEG = 51.652
DEFAULT_LON_DEG = 39.256
#: field height above the WGS-84 ellipsoid, m: where the stand stands
STAND_HEIGHT_M = 118.0
#: cruise height of the flight motions, m
CRUISE_HEIGHT_M = 10000.0
#: start height of the climb, m (a departure climb from low altitude)
CLIMB_START_HEIGHT_M = 2000.0
DEFAULT_DURATION_S = 600.0
#: output rate of the generators (the method's telemetry is 1 Hz)
SAMPLE_STEP_S = 1.0
#: margin that keeps the spline's end effect out of [0, duration] (see "Margins" above)
EDGE_MARGIN_S = 30.0
#: Runge-Kutta step for the position, s: motions change over >= 10 s, so the RK4 error
#: (~(step / 10 s)^5 of the displacement) is far below a millimetre
POSITION_STEP_S = 0.25

#: small but non-zero attitude of a unit at rest, so no error term vanishes by symmetry
SMALL_PITCH_DEG = 1.2
SMALL_ROLL_DEG = -0.8
#: heading of the stationary unit and start heading of the rotations and flights (not a
#: cardinal direction, so north and east channels are both excited)
STAND_HEADING_DEG = 30.0
FLIGHT_HEADING_DEG = 60.0

#: stand rotations: each move of ``move_s`` is followed by a hold of ``hold_s``
STAND_MOVE_S = 30.0
STAND_HOLD_S = 30.0
PSI_STEP_DEG = 90.0
THETA_AMPLITUDE_DEG = 45.0  # keeps well clear of the Euler singularity at 90 deg
GAMMA_AMPLITUDE_DEG = 60.0

#: an airliner in cruise (IL-96-300 class)
CRUISE_SPEED_MPS = 230.0
#: level-flight angle of attack at ``CRUISE_SPEED_MPS``; it scales as 1/V^2 (constant lift)
CRUISE_ALPHA_DEG = 2.5
#: straight lead-in and lead-out of the flight manoeuvres, and their ramp time
LEAD_S = 60.0
TRAIL_S = 60.0
RAMP_S = 20.0

ACCEL_START_SPEED_MPS = 150.0
ACCEL_END_SPEED_MPS = 230.0
TURN_BANK_DEG = 25.0
#: climb: speed and height gained between the two levels
CLIMB_SPEED_MPS = 180.0
CLIMB_HEIGHT_GAIN_M = 6000.0
#: roll manoeuvre: bank to either side and back, each move in ``ROLL_MOVE_S``
ROLL_AMPLITUDE_DEG = 30.0
ROLL_MOVE_S = 10.0
ROLL_HOLD_S = 20.0

#: peak slope of the quintic smoothstep, ds/du at u = 1/2 (peak rate = 1.875 amplitude / time)
SMOOTHSTEP_PEAK_SLOPE = 1.875


class MotionSamples(NamedTuple):
    """1 Hz samples of a motion, in the argument order of :func:`fit_trajectory`.

    t (n,) s from 0; lat, lon (n,) rad (lon wrapped to (-pi, pi]); h (n,) m above the
    ellipsoid; euler (n, 3) (psi in [0, 2 pi), theta, gamma) rad; v_n (n, 3) m/s on (N, H, E).
    """

    t: NDArray
    lat: NDArray
    lon: NDArray
    h: NDArray
    euler: NDArray
    v_n: NDArray


# --- smooth primitives --------------------------------------------------------------------------


def smoothstep(u: NDArray) -> NDArray:
    """Quintic smoothstep ``10u^3 - 15u^4 + 6u^5`` on [0, 1], 0 before and 1 after (C2)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def smoothstep_integral(u: NDArray) -> NDArray:
    """``int_0^u smoothstep``: ``u^6 - 3u^5 + 2.5u^4`` on [0, 1], ``u - 1/2`` after, 0 before."""
    u = np.asarray(u, dtype=float)
    inside = np.clip(u, 0.0, 1.0)
    inner = inside**4 * (2.5 + inside * (-3.0 + inside))
    return inner + np.maximum(u - 1.0, 0.0)


def window(t: NDArray, start: float, stop: float, ramp: float) -> NDArray:
    """1 between ``start + ramp`` and ``stop - ramp``, smoothstep ramps outside, 0 beyond."""
    return smoothstep((t - start) / ramp) - smoothstep((t - (stop - ramp)) / ramp)


def window_integral(t: NDArray, start: float, stop: float, ramp: float) -> NDArray:
    """``int_start^t window``; its final value is ``stop - start - ramp``."""
    return ramp * (
        smoothstep_integral((t - start) / ramp) - smoothstep_integral((t - (stop - ramp)) / ramp)
    )


def staircase(
    t: NDArray, steps: list[float], first: float, move_s: float, hold_s: float
) -> NDArray:
    """Sum of smooth steps: ``steps[i]`` over ``[first + i (move + hold), ... + move]``."""
    out = np.zeros_like(np.asarray(t, dtype=float))
    for i, delta in enumerate(steps):
        out += delta * smoothstep((t - first - i * (move_s + hold_s)) / move_s)
    return out


def _step_count(duration_s: float, move_s: float, hold_s: float, multiple: int = 1) -> int:
    """How many move-and-hold cycles fit after an initial hold (the motion ends at rest).

    The count is rounded down to a ``multiple`` (2 for the tilt patterns, so they end level).
    """
    n = max(int((duration_s - hold_s) // (move_s + hold_s)), 0)
    return n - n % multiple


def _cycle(pattern: tuple[float, ...], n: int) -> list[float]:
    return [pattern[i % len(pattern)] for i in range(n)]


def _check_window(duration_s: float, lead_s: float, trail_s: float, ramp_s: float) -> None:
    if duration_s < lead_s + trail_s + 2.0 * ramp_s:
        raise ValueError(
            f"duration {duration_s} s is too short for a manoeuvre with lead {lead_s} s, "
            f"trail {trail_s} s and ramps of {ramp_s} s; give a longer duration_s"
        )


# --- sampling and position integration ----------------------------------------------------------

EulerFn = Callable[[NDArray], NDArray]
VelocityFn = Callable[[NDArray], NDArray]


def _integrate_position(
    t_end: float, lat0: float, lon0: float, h0: float, velocity: VelocityFn
) -> NDArray:
    """RK4 of (lambda, phi, h)' = position_rate(phi, h, v_n(t)) from t = 0 to ``t_end``.

    ``t_end`` is a multiple of ``SAMPLE_STEP_S`` and may be negative (integration backwards);
    returns (lon, lat, h) (n, 3) at t = 0, +-1 sample step, ..., ``t_end``.
    """
    per_sample = int(round(SAMPLE_STEP_S / POSITION_STEP_S))
    n = int(round(abs(t_end) / SAMPLE_STEP_S)) * per_sample
    step = math.copysign(SAMPLE_STEP_S / per_sample, t_end)
    # the velocity is a closed-form function of time: evaluate it at all RK4 stages at once
    v_nodes = np.asarray(velocity(np.arange(2 * n + 1) * 0.5 * step), dtype=float)
    state = np.empty((n + 1, 3))
    state[0] = lon0, lat0, h0
    for k in range(n):
        y = state[k]
        v0, vh, v1 = v_nodes[2 * k], v_nodes[2 * k + 1], v_nodes[2 * k + 2]
        k1 = earth.position_rate(y[1], y[2], v0)
        k2 = earth.position_rate(y[1] + 0.5 * step * k1[1], y[2] + 0.5 * step * k1[2], vh)
        k3 = earth.position_rate(y[1] + 0.5 * step * k2[1], y[2] + 0.5 * step * k2[2], vh)
        k4 = earth.position_rate(y[1] + step * k3[1], y[2] + step * k3[2], v1)
        state[k + 1] = y + step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return state[::per_sample]


def _whole_steps(value_s: float, what: str, minimum: int) -> int:
    n = int(round(value_s / SAMPLE_STEP_S))
    if n < minimum or not math.isclose(n * SAMPLE_STEP_S, value_s, rel_tol=1e-9, abs_tol=1e-9):
        raise ValueError(f"{what} must be a multiple of {SAMPLE_STEP_S} s (>= {minimum} steps)")
    return n


def _sample(
    duration_s: float,
    margin_s: float,
    lat0: float,
    lon0: float,
    h0: float,
    euler: EulerFn,
    velocity: VelocityFn,
) -> MotionSamples:
    """Sample a motion given by closed-form attitude and velocity at 1 Hz.

    The motion's clock starts at 0 at (lat0, lon0, h0); the samples run from ``-margin_s`` to
    ``duration_s + margin_s``, the margins continuing the steady motion before and after.
    """
    n = _whole_steps(duration_s, "duration_s", 1)
    n_margin = _whole_steps(margin_s, "margin_s", 0)
    t = np.arange(-n_margin, n + n_margin + 1) * SAMPLE_STEP_S
    after = _integrate_position(float(t[-1]), lat0, lon0, h0, velocity)
    before = _integrate_position(float(t[0]), lat0, lon0, h0, velocity)[:0:-1]
    pos = np.concatenate([before, after]) if n_margin else after
    e = np.array(euler(t), dtype=float)
    e[:, 0] = np.mod(e[:, 0], 2.0 * np.pi)
    lon = wrap_pi(pos[:, 0])
    v_n = np.array(velocity(t), dtype=float)
    return MotionSamples(t, pos[:, 1].copy(), lon, pos[:, 2].copy(), e, v_n)


def _attitude(
    t: NDArray, psi: NDArray | float, theta: NDArray | float, gamma: NDArray | float
) -> NDArray:
    """Euler angles (n, 3) from per-angle values or constants, broadcast over ``t``."""
    t = np.asarray(t, dtype=float)
    return np.stack([np.broadcast_to(a, t.shape) for a in (psi, theta, gamma)], axis=-1)


def _at_rest(t: NDArray) -> NDArray:
    return np.zeros(np.shape(t) + (3,))


def _flight_velocity(speed: NDArray, heading: NDArray, v_up: NDArray) -> NDArray:
    """Ground velocity (N, H, E) from horizontal speed, heading (= track) and vertical speed."""
    return np.stack([speed * np.cos(heading), v_up, speed * np.sin(heading)], axis=-1)


def level_alpha(speed_mps: NDArray) -> NDArray:
    """Level-flight angle of attack, rad: lift ~ V^2 alpha at fixed weight, anchored in cruise."""
    return math.radians(CRUISE_ALPHA_DEG) * (CRUISE_SPEED_MPS / np.asarray(speed_mps)) ** 2


# --- the nine motions ---------------------------------------------------------------------------


def stationary(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = STAND_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = STAND_HEADING_DEG,
    pitch_deg: float = SMALL_PITCH_DEG,
    roll_deg: float = SMALL_ROLL_DEG,
) -> MotionSamples:
    """(1) The unit at rest at a fixed heading with small pitch and roll.

    Parameters
    ----------
    duration_s : s, a multiple of 1 s
    lat0, lon0 : rad; h0 : m above the ellipsoid (the position at t = 0)
    margin_s : s, steady motion sampled before 0 and after ``duration_s`` (module "Margins")
    heading_deg, pitch_deg, roll_deg : the constant attitude, deg
    """
    att = np.radians([heading_deg, pitch_deg, roll_deg])
    return _sample(duration_s, margin_s, lat0, lon0, h0, lambda t: _attitude(t, *att), _at_rest)


def psi_rotation(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = STAND_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = STAND_HEADING_DEG,
    step_deg: float = PSI_STEP_DEG,
    move_s: float = STAND_MOVE_S,
    hold_s: float = STAND_HOLD_S,
    back_and_forth: bool = False,
    pitch_deg: float = SMALL_PITCH_DEG,
    roll_deg: float = SMALL_ROLL_DEG,
) -> MotionSamples:
    """(2) Heading rotations on a stand: hold, turn by ``step_deg``, hold, ... (small tilt).

    With ``back_and_forth`` the turns alternate (+step, -step); otherwise the unit keeps turning
    the same way (four 90 deg steps make a full revolution). The last move ends at rest.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : start heading, deg
    step_deg : heading change of one move, deg
    move_s, hold_s : duration of one move and of the holds between (and before the first), s
    pitch_deg, roll_deg : the constant small tilt, deg
    """
    n = _step_count(duration_s, move_s, hold_s)
    step = math.radians(step_deg)
    steps = _cycle((step, -step) if back_and_forth else (step,), n)
    psi0, theta, gamma = np.radians([heading_deg, pitch_deg, roll_deg])

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi0 + staircase(t, steps, hold_s, move_s, hold_s), theta, gamma)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, _at_rest)


#: the tilt patterns return to the rest attitude after every second move
TILT_MOVES_PER_RETURN = 2


def _tilt_pattern(amplitude: float) -> tuple[float, ...]:
    """0 -> +A -> 0 -> -A -> 0: both directions of the tilt, returning to level each time."""
    return (amplitude, -amplitude, -amplitude, amplitude)


def theta_rotation(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = STAND_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = STAND_HEADING_DEG,
    amplitude_deg: float = THETA_AMPLITUDE_DEG,
    move_s: float = STAND_MOVE_S,
    hold_s: float = STAND_HOLD_S,
    pitch_deg: float = SMALL_PITCH_DEG,
    roll_deg: float = SMALL_ROLL_DEG,
) -> MotionSamples:
    """(3) Pitch rotations on a stand: level -> +A -> level -> -A -> level ..., small roll.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : the constant heading, deg
    amplitude_deg : pitch excursion A from the rest pitch ``pitch_deg``, deg (|pitch| < 90)
    move_s, hold_s : duration of one move and of the holds, s
    roll_deg : the constant small roll, deg
    """
    if abs(pitch_deg) + abs(amplitude_deg) >= 90.0:
        raise ValueError("pitch must stay below 90 deg (Euler-angle singularity)")
    n = _step_count(duration_s, move_s, hold_s, TILT_MOVES_PER_RETURN)
    steps = _cycle(_tilt_pattern(math.radians(amplitude_deg)), n)
    psi, theta0, gamma = np.radians([heading_deg, pitch_deg, roll_deg])

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi, theta0 + staircase(t, steps, hold_s, move_s, hold_s), gamma)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, _at_rest)


def gamma_rotation(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = STAND_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = STAND_HEADING_DEG,
    amplitude_deg: float = GAMMA_AMPLITUDE_DEG,
    move_s: float = STAND_MOVE_S,
    hold_s: float = STAND_HOLD_S,
    pitch_deg: float = SMALL_PITCH_DEG,
    roll_deg: float = SMALL_ROLL_DEG,
) -> MotionSamples:
    """(4) Roll rotations on a stand: level -> +A -> level -> -A -> level ..., small pitch.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : the constant heading, deg
    amplitude_deg : roll excursion A from the rest roll ``roll_deg``, deg
    move_s, hold_s : duration of one move and of the holds, s
    pitch_deg : the constant small pitch, deg
    """
    n = _step_count(duration_s, move_s, hold_s, TILT_MOVES_PER_RETURN)
    steps = _cycle(_tilt_pattern(math.radians(amplitude_deg)), n)
    psi, theta, gamma0 = np.radians([heading_deg, pitch_deg, roll_deg])

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi, theta, gamma0 + staircase(t, steps, hold_s, move_s, hold_s))

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, _at_rest)


def straight(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = CRUISE_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = FLIGHT_HEADING_DEG,
    speed_mps: float = CRUISE_SPEED_MPS,
) -> MotionSamples:
    """(5) Uniform straight level flight: constant speed and heading, wings level.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : heading (= track), deg
    speed_mps : ground speed, m/s
    """
    psi = math.radians(heading_deg)
    theta = float(level_alpha(speed_mps))

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi, theta, 0.0)

    def velocity(t: NDArray) -> NDArray:
        t = np.asarray(t, dtype=float)
        return _flight_velocity(np.full(t.shape, speed_mps), np.full(t.shape, psi), 0.0 * t)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, velocity)


def accelerated(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = CRUISE_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = FLIGHT_HEADING_DEG,
    start_speed_mps: float = ACCEL_START_SPEED_MPS,
    end_speed_mps: float = ACCEL_END_SPEED_MPS,
    lead_s: float = LEAD_S,
    trail_s: float = TRAIL_S,
    ramp_s: float = RAMP_S,
) -> MotionSamples:
    """(6) Straight level flight, uniformly accelerated from one speed to another.

    The acceleration builds up over ``ramp_s`` after a lead-in of ``lead_s``, stays constant,
    and fades out ``trail_s`` before the end; its value is what the speed change needs. The
    angle of attack (pitch) follows the speed as in level flight.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : heading (= track), deg
    start_speed_mps, end_speed_mps : ground speed before and after, m/s
    lead_s, trail_s, ramp_s : s
    """
    _check_window(duration_s, lead_s, trail_s, ramp_s)
    psi = math.radians(heading_deg)
    stop = duration_s - trail_s
    accel = (end_speed_mps - start_speed_mps) / (stop - lead_s - ramp_s)

    def speed(t: NDArray) -> NDArray:
        return start_speed_mps + accel * window_integral(t, lead_s, stop, ramp_s)

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi, level_alpha(speed(t)), 0.0)

    def velocity(t: NDArray) -> NDArray:
        t = np.asarray(t, dtype=float)
        return _flight_velocity(speed(t), np.full(t.shape, psi), 0.0 * t)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, velocity)


def turn(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = CRUISE_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = FLIGHT_HEADING_DEG,
    speed_mps: float = CRUISE_SPEED_MPS,
    bank_deg: float = TURN_BANK_DEG,
    lead_s: float = LEAD_S,
    trail_s: float = TRAIL_S,
    ramp_s: float = RAMP_S,
) -> MotionSamples:
    """(7) A level coordinated turn in heading at constant speed, straight before and after.

    The turn rate ``psi' = g tan(bank) / V`` ramps in over ``ramp_s`` after ``lead_s`` of
    straight flight and out ``trail_s`` before the end; the roll follows the actual rate,
    ``gamma = atan(V psi' / g)`` (positive bank: right turn). ``g`` is the normal gravity at the
    start point.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : start heading, deg
    speed_mps : ground speed, m/s
    bank_deg : bank of the steady turn, deg (negative: left turn)
    lead_s, trail_s, ramp_s : s
    """
    _check_window(duration_s, lead_s, trail_s, ramp_s)
    g = float(earth.normal_gravity(lat0, h0))
    psi0 = math.radians(heading_deg)
    rate = g * math.tan(math.radians(bank_deg)) / speed_mps
    stop = duration_s - trail_s
    theta = float(level_alpha(speed_mps))

    def heading(t: NDArray) -> NDArray:
        return psi0 + rate * window_integral(t, lead_s, stop, ramp_s)

    def euler(t: NDArray) -> NDArray:
        bank = np.arctan(speed_mps * rate * window(t, lead_s, stop, ramp_s) / g)
        return _attitude(t, heading(t), theta, bank)

    def velocity(t: NDArray) -> NDArray:
        t = np.asarray(t, dtype=float)
        return _flight_velocity(np.full(t.shape, speed_mps), heading(t), 0.0 * t)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, velocity)


def climb(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = CLIMB_START_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = FLIGHT_HEADING_DEG,
    speed_mps: float = CLIMB_SPEED_MPS,
    height_gain_m: float = CLIMB_HEIGHT_GAIN_M,
    lead_s: float = LEAD_S,
    trail_s: float = TRAIL_S,
    ramp_s: float = RAMP_S,
) -> MotionSamples:
    """(8) A straight climb at constant airspeed from level flight to level flight.

    The vertical speed ramps in after ``lead_s``, holds, and ramps out ``trail_s`` before the end,
    its value set by ``height_gain_m``; the horizontal speed keeps the total speed constant.
    Pitch is the flight-path angle plus the level-flight angle of attack.

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : heading (= track), deg
    speed_mps : total (along-path) speed, m/s
    height_gain_m : height gained, m (negative: a descent)
    lead_s, trail_s, ramp_s : s
    """
    _check_window(duration_s, lead_s, trail_s, ramp_s)
    psi = math.radians(heading_deg)
    stop = duration_s - trail_s
    v_up_max = height_gain_m / (stop - lead_s - ramp_s)
    if abs(v_up_max) >= speed_mps:
        raise ValueError("the climb needs a vertical speed above the airspeed; climb less")
    alpha = float(level_alpha(speed_mps))

    def v_up(t: NDArray) -> NDArray:
        return v_up_max * window(t, lead_s, stop, ramp_s)

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi, alpha + np.arcsin(v_up(t) / speed_mps), 0.0)

    def velocity(t: NDArray) -> NDArray:
        t = np.asarray(t, dtype=float)
        vu = v_up(t)
        return _flight_velocity(np.sqrt(speed_mps**2 - vu**2), np.full(t.shape, psi), vu)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, velocity)


def roll_manoeuvre(
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float = CRUISE_HEIGHT_M,
    *,
    margin_s: float = 0.0,
    heading_deg: float = FLIGHT_HEADING_DEG,
    speed_mps: float = CRUISE_SPEED_MPS,
    amplitude_deg: float = ROLL_AMPLITUDE_DEG,
    move_s: float = ROLL_MOVE_S,
    hold_s: float = ROLL_HOLD_S,
) -> MotionSamples:
    """(9) Uniform straight level flight with roll to either side and back (no turn).

    Roll goes level -> +A -> level -> -A -> level ... while heading and velocity stay constant
    (a test motion: the roll is decoupled from the track, as with cross-controlled flight).

    Parameters
    ----------
    duration_s, lat0, lon0, h0, margin_s : as for :func:`stationary`
    heading_deg : heading (= track), deg
    speed_mps : ground speed, m/s
    amplitude_deg : roll excursion, deg
    move_s, hold_s : duration of one roll move and of the holds, s
    """
    psi = math.radians(heading_deg)
    theta = float(level_alpha(speed_mps))
    n = _step_count(duration_s, move_s, hold_s, TILT_MOVES_PER_RETURN)
    steps = _cycle(_tilt_pattern(math.radians(amplitude_deg)), n)

    def euler(t: NDArray) -> NDArray:
        return _attitude(t, psi, theta, staircase(t, steps, hold_s, move_s, hold_s))

    def velocity(t: NDArray) -> NDArray:
        t = np.asarray(t, dtype=float)
        return _flight_velocity(np.full(t.shape, speed_mps), np.full(t.shape, psi), 0.0 * t)

    return _sample(duration_s, margin_s, lat0, lon0, h0, euler, velocity)


# --- registry -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class MotionSpec:
    """One of the method's test motions.

    number : 1..9 as in the method; name : registry key; title : the method's wording
    on_stand : True for the motions of the unit on a stand (zero velocity, fixed position)
    generate : the generator, ``generate(duration_s, lat0, lon0, h0, **params)``
    default_h0 : m, the generator's default height
    """

    number: int
    name: str
    title: str
    on_stand: bool
    generate: Callable[..., MotionSamples]
    default_h0: float


MOTIONS: dict[str, MotionSpec] = {
    spec.name: spec
    for spec in (
        MotionSpec(1, "stationary", "stationary, small theta, gamma", True, stationary,
                   STAND_HEIGHT_M),
        MotionSpec(2, "psi_rotation", "rotations in psi, small theta, gamma", True, psi_rotation,
                   STAND_HEIGHT_M),
        MotionSpec(3, "theta_rotation", "rotations in theta, small gamma", True, theta_rotation,
                   STAND_HEIGHT_M),
        MotionSpec(4, "gamma_rotation", "rotations in gamma, small theta", True, gamma_rotation,
                   STAND_HEIGHT_M),
        MotionSpec(5, "straight", "uniform straight flight", False, straight, CRUISE_HEIGHT_M),
        MotionSpec(6, "accelerated", "straight uniformly accelerated flight", False, accelerated,
                   CRUISE_HEIGHT_M),
        MotionSpec(7, "turn", "turn in psi, small theta, gamma", False, turn, CRUISE_HEIGHT_M),
        MotionSpec(8, "climb", "climb", False, climb, CLIMB_START_HEIGHT_M),
        MotionSpec(9, "roll_manoeuvre", "straight flight with a roll manoeuvre", False,
                   roll_manoeuvre, CRUISE_HEIGHT_M),
    )
}  # fmt: skip
"""The nine test motions in the method's order, by name."""


def motion_spec(name_or_number: str | int) -> MotionSpec:
    """The :class:`MotionSpec` for a name (``"turn"``) or the method's number (1..9)."""
    if isinstance(name_or_number, int | np.integer):
        for spec in MOTIONS.values():
            if spec.number == name_or_number:
                return spec
        raise KeyError(f"there is no motion number {name_or_number}; use 1..{len(MOTIONS)}")
    if name_or_number not in MOTIONS:
        raise KeyError(f"there is no motion {name_or_number!r}; use one of {', '.join(MOTIONS)}")
    return MOTIONS[name_or_number]


def motion(
    name_or_number: str | int,
    duration_s: float = DEFAULT_DURATION_S,
    lat0: float = math.radians(DEFAULT_LAT_DEG),
    lon0: float = math.radians(DEFAULT_LON_DEG),
    h0: float | None = None,
    **params: float | bool,
) -> MotionSamples:
    """1 Hz samples of one of the nine test motions.

    Parameters
    ----------
    name_or_number : a key of :data:`MOTIONS` or the method's number 1..9
    duration_s : s, a multiple of 1 s
    lat0, lon0 : start point, rad
    h0 : start height above the ellipsoid, m; None: the motion's default (the field height for
        the stand motions, cruise height for the flights, a low level for the climb)
    **params : keyword parameters of the generator (e.g. ``heading_deg``, ``bank_deg``)

    Returns
    -------
    MotionSamples, to be unpacked into :func:`ingest.trajectory.fit_trajectory`
    """
    spec = motion_spec(name_or_number)
    height = spec.default_h0 if h0 is None else h0
    return spec.generate(duration_s, lat0, lon0, height, **params)
