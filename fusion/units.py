"""Units engineers quote, as factors to SI (multiply a quoted value to get SI)."""

from __future__ import annotations

import math

STANDARD_GRAVITY = 9.80665  #: m/s^2, the g of "micro-g" (CGPM 1901)
FOOT = 0.3048  #: m
KNOT = 1852.0 / 3600.0  #: m/s
HOUR = 3600.0  #: s

FACTORS: dict[str, float] = {
    # angles
    "rad": 1.0,
    "deg": math.pi / 180.0,
    "arcmin": math.pi / 180.0 / 60.0,
    "arcsec": math.pi / 180.0 / 3600.0,
    "mrad": 1e-3,
    "urad": 1e-6,
    # angular rates
    "rad/s": 1.0,
    "deg/s": math.pi / 180.0,
    "deg/h": math.pi / 180.0 / HOUR,
    # angle random walk
    "deg/sqrt(h)": math.pi / 180.0 / math.sqrt(HOUR),
    "rad/sqrt(s)": 1.0,
    # accelerations
    "m/s^2": 1.0,
    "g": STANDARD_GRAVITY,
    "mg": 1e-3 * STANDARD_GRAVITY,
    "ug": 1e-6 * STANDARD_GRAVITY,
    # velocity random walk
    "m/s/sqrt(h)": 1.0 / math.sqrt(HOUR),
    "ug/sqrt(Hz)": 1e-6 * STANDARD_GRAVITY,
    "m/s/sqrt(s)": 1.0,
    # dimensionless
    "1": 1.0,
    "ppm": 1e-6,
    "%": 1e-2,
    # lengths, speeds, times
    "m": 1.0,
    "ft": FOOT,
    "m/s": 1.0,
    "kt": KNOT,
    "ft/min": FOOT / 60.0,
    "s": 1.0,
    "h": HOUR,
    "Hz": 1.0,
}
