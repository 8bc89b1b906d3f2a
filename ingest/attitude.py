"""Attitude where the record has none: coordinated flight along the smoothed motion.

Heading from the track, pitch from the flight-path angle, roll from a coordinated turn
(tan roll = ground speed x turn rate / g). Pitch from the flight-path angle leaves out the
angle of attack (a few degrees on an airliner), and heading from the track the crab angle
into the wind: the simulated IMU then senses the lift along body Y and no sideslip. The
angles come from the smoothed trajectory, not the samples, so the noise of the positions
does not go into them (the roll rate is part of the envelope verdict, :mod:`ingest.envelope`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from fusion import earth
from ingest.trajectory import Trajectory

#: the Euler angles by name, in the order of ``euler`` arrays
ATTITUDE = ("heading", "pitch", "roll")
#: below this ground speed the track is undefined and the derived heading is held (m/s)
MIN_TRACK_SPEED_MPS = 2.0


def derive_attitude(t: NDArray, traj: Trajectory) -> NDArray:
    """Heading from track, pitch from flight-path angle, roll from a coordinated turn (rad).

    Returns
    -------
    (n, 3) rad: heading in [0, 2 pi), pitch, roll
    """
    mo = traj.at(t)
    gs = np.hypot(mo.v_n[:, 0], mo.v_n[:, 2])
    track = np.arctan2(mo.v_n[:, 2], mo.v_n[:, 0])
    moving = gs > MIN_TRACK_SPEED_MPS
    if not moving.any():
        track = np.zeros_like(track)
    else:
        idx = np.where(moving, np.arange(len(t)), 0)
        np.maximum.accumulate(idx, out=idx)
        idx[: np.argmax(moving)] = np.argmax(moving)  # before the first motion: first track
        track = track[idx]
    track = np.unwrap(track)
    turn_rate = np.gradient(track, t)
    g = earth.normal_gravity(mo.lat, mo.h)
    pitch = np.arctan2(mo.v_n[:, 1], np.maximum(gs, MIN_TRACK_SPEED_MPS))
    roll = np.where(moving, np.arctan(gs * turn_rate / g), 0.0)
    return np.stack([np.mod(track, 2 * np.pi), pitch, roll], axis=-1)


def complete_attitude(
    t: NDArray, recorded: NDArray | None, derived: list[str], motion: Trajectory
) -> NDArray:
    """The recorded attitude with the angles named in ``derived`` (all of them without a
    recorded one) replaced by :func:`derive_attitude` of ``motion``.

    Parameters
    ----------
    t : (n,) s; recorded : (n, 3) rad or None; derived : names from ``ATTITUDE``
    motion : the trajectory whose velocity the coordinated attitude follows

    Returns
    -------
    (n, 3) rad
    """
    euler = np.zeros((len(t), 3)) if recorded is None else recorded.copy()
    if derived:
        coordinated = derive_attitude(t, motion)
        for k, a in enumerate(ATTITUDE):
            if a in derived:
                euler[:, k] = coordinated[:, k]
    return euler
