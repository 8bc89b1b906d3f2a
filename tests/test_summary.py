"""fusion.summary: the rules of the run's figures on series whose figures are known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusion.summary import (
    RECONVERGENCE_S,
    InstrumentFinal,
    SummaryInputs,
    chi2_band,
    figures,
    recorded_time,
    with_gnss_mask,
)

STEPS = 200  #: 1 s steps, t = 0 ... 199 s
OUTAGE = (50.0, 70.0)  #: steps 50 ... 69 inside
# a 9-dof band is about (2.70, 19.02): these NEES values are inside, below, above
INSIDE, BELOW, ABOVE = 9.0, 1.0, 30.0


def _inputs(**changes) -> SummaryInputs:
    t = np.arange(STEPS, dtype=float)
    radial = np.where((t >= 50) & (t < 70), t - 40.0, 1.0)  # 10 ... 29 m inside, 1 m outside
    radial[60] = 100.0  # the peak, at t = 60 s
    position = np.tile([3.0, -4.0, 0.0], (STEPS, 1))
    position[(t >= 50) & (t < 70 + RECONVERGENCE_S)] = 1e6  # must not count "with GNSS"
    nees = np.full(STEPS, INSIDE)
    nees[:20], nees[20:30] = BELOW, ABOVE  # 150 of 200 steps inside the band
    values = {
        "t": t,
        "position_error": position,
        "velocity_error": position * 0.01,
        "attitude_error": position * 2.0,
        "radial_error": radial,
        "sigma_north": 0.3 * t,
        "sigma_east": 0.4 * t,  # hypot: 0.5 t
        "nees": nees,
        "nees_dof": 9,
        "outages": [OUTAGE],
        "alignment": {
            "alignment_s": 10.0,
            "heading_error_rad": math.radians(0.1),
            "heading_error_method_rad": math.radians(-0.05),
        },  # fmt: skip
        "instruments": [InstrumentFinal("gyro_bias/x", "deg/h", 0.01, 0.012, 0.001)],
    }
    return SummaryInputs(**(values | changes))


def test_outage_end_is_the_last_step_before_the_fix_returns() -> None:
    (o,) = figures(_inputs()).outages
    assert (o.start_s, o.end_s) == OUTAGE
    assert o.radial_end_m == 29.0  # t = 69 s, not 70 s (the first fix back)
    assert o.sigma_end_m == pytest.approx(0.5 * 69.0, rel=1e-15)
    assert (o.radial_max_m, o.t_max_s) == (100.0, 60.0)
    assert o.sigma_max_m == pytest.approx(30.0, rel=1e-15)
    inside = np.r_[np.arange(10.0, 30.0)]
    inside[10] = 100.0
    assert o.radial_rms_m == pytest.approx(math.sqrt(np.mean(inside**2)), rel=1e-15)


def test_rms_with_gnss_leaves_out_the_outage_and_the_reconvergence() -> None:
    fig = figures(_inputs())
    assert fig.rms_position_m == (3.0, 4.0, 0.0)
    assert fig.rms_velocity_mps == pytest.approx((0.03, 0.04, 0.0), rel=1e-15)
    assert fig.rms_attitude_arcmin == (6.0, 8.0, 0.0)
    assert fig.rms_horizontal_m == 3.0
    t = np.arange(STEPS, dtype=float)
    mask = with_gnss_mask(t, [OUTAGE])
    assert mask.sum() == STEPS - 20 - int(RECONVERGENCE_S)
    assert mask[49] and not mask[50] and not mask[129] and mask[130]


def test_nees_mean_and_share_inside_the_band() -> None:
    fig = figures(_inputs())
    assert fig.nees_mean == pytest.approx((20 * BELOW + 10 * ABOVE + 170 * INSIDE) / STEPS)
    assert fig.nees_in_band == 170 / STEPS
    assert fig.nees_band == chi2_band(9)
    lo, hi = fig.nees_band
    assert BELOW < lo < INSIDE < hi < ABOVE


def test_alignment_and_instruments_pass_through_in_display_units() -> None:
    fig = figures(_inputs())
    assert fig.alignment.heading_error_arcmin == pytest.approx(6.0, rel=1e-14)
    assert fig.alignment.method_arcmin == pytest.approx(-3.0, rel=1e-14)
    assert fig.instruments == [InstrumentFinal("gyro_bias/x", "deg/h", 0.01, 0.012, 0.001)]
    assert figures(_inputs(alignment={})).alignment is None  # an airborne start


def test_an_outage_without_steps_has_no_figures_and_masks_nothing() -> None:
    fig = figures(_inputs(outages=[(500.0, 600.0)]))  # after the last step
    assert fig.outages == []
    big = 20 + int(RECONVERGENCE_S)  # the 1e6 m steps now count as "with GNSS"
    want = math.sqrt(((STEPS - big) * 9.0 + big * 1e12) / STEPS)
    assert fig.rms_position_m[0] == pytest.approx(want, rel=1e-12)


def test_figures_are_plain_json() -> None:
    import json

    d = figures(_inputs()).as_dict()
    assert json.loads(json.dumps(d)) == json.loads(json.dumps(d, allow_nan=False))
    assert d["outages"][0]["radial_end_m"] == 29.0


def test_recorded_time_is_the_nanosecond_grid() -> None:
    t = np.array([0.3, 1.0000000004, 5199.0, 7198.9999999996])
    np.testing.assert_array_equal(recorded_time(t), [0.3, 1.0, 5199.0, 7199.0])
