"""The observability and correlation parts of a recording: what a reader sees.

mu_i is +inf where a state lies in the null space of the sliding window, which a line plot
shows as a gap; each state therefore has a lane (``null_space/<state>``) saying when. The
correlation tensor cannot carry a label per index, so a legend document names the state of
every row and column.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from fusion import observability as ob
from fusion.profile import load_profile
from fusion.states import BLOCKS, LAYOUT_15, LAYOUT_33
from ingest import motion_study as ms
from recordings import blueprint as bp
from recordings import rrd
from recordings.reader import Recording

PROFILE = load_profile("navigation")


def test_null_space_states_mark_every_change():
    mu_i = np.array([np.nan, np.nan, 1.5, np.inf, np.inf, 2.0, 2.5, np.inf])
    idx, states = rrd.null_space_states(mu_i)
    assert idx.tolist() == [0, 2, 3, 5, 7]
    assert states == [
        "not computed",
        "observable",
        "in the null space",
        "observable",
        "in the null space",
    ]


@pytest.mark.parametrize("layout", [LAYOUT_33, LAYOUT_15], ids=["33", "15"])
def test_correlation_legend_names_every_row(layout):
    text = bp.correlation_legend(layout)
    rows = [line for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(rows) == len(layout.blocks)
    covered = []
    for line, block in zip(rows, layout.blocks, strict=True):
        span, name, comps, _ = (c.strip() for c in line.strip("|").split("|"))
        lo, hi = (int(x) for x in span.split("-"))
        assert name == block and comps == ", ".join(BLOCKS[block].components)
        assert hi - lo + 1 == len(BLOCKS[block].components)
        covered += list(range(lo, hi + 1))
    assert covered == list(range(layout.size))  # contiguous, in the registry's order


@functools.cache
def _recorded(tmp: str):
    traj = ms.motion_trajectory("stationary", 300.0)
    result, _ = ms.run_motion(ms.motion_streams(traj, 300.0, PROFILE, 0), PROFILE)
    ob.fill(result, PROFILE, window_s=100.0, node_spacing_s=10.0)
    path = rrd.write(result, f"{tmp}/stationary.rrd")
    return result, Recording(path)


def test_recording_has_a_null_space_lane_per_state_and_the_legend(tmp_path_factory):
    result, rec = _recorded(str(tmp_path_factory.mktemp("obs_rrd")))
    layout = result.filt.layout
    for name in ("gyro_misalignment/xy", "position/lat", "accel_bias/y"):
        lane = rec.states(bp.null_space_path(name))
        mu_i = result.filt.mu_i[:, layout.names.index(name)]
        # the state at every step is the last change at or before it
        at = np.searchsorted(lane.index.to_numpy(), result.t + 1e-9, side="right") - 1
        got = lane.to_numpy()[at]
        want = np.where(
            np.isnan(mu_i),
            "not computed",
            np.where(np.isinf(mu_i), "in the null space", "observable"),
        )
        assert (got == want).all(), name
    # a misalignment is never observable by itself, a position error always is
    assert set(rec.states(bp.null_space_path("gyro_misalignment/xy"))) <= {
        "not computed",
        "in the null space",
    }
    assert "in the null space" not in set(rec.states(bp.null_space_path("position/lat")))
    legend = rec.text(bp.CORRELATION_LEGEND)
    assert "accel_misalignment" in legend and "| 0-2 | position |" in legend
