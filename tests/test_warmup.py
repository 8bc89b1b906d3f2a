"""The kernels compiled ahead by the two shares of :mod:`fusion.warmup` are the ones a real run
needs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fusion.warmup import stationary_streams

ROOT = Path(__file__).resolve().parent.parent

#: a real run in a fresh process: which of replay's own kernels did it compile itself?
PROBE = """
import json, sys
from numba.core import event
compiled = []
class Listener(event.Listener):
    def on_start(self, ev):
        f = ev.data["dispatcher"].py_func
        if f.__module__.split(".")[0] == "fusion":
            compiled.append(f.__module__ + "." + f.__qualname__)
    def on_end(self, ev):
        pass
if sys.argv[2] == "full":  # this process compiles the first share, as replay run does
    from fusion.warmup import compile_share
    compile_share("first")
event.register("numba:compile", Listener())
if sys.argv[2] == "small":  # the control: one small kernel, compiled on a cold cache
    from fusion.error_model import sensor_error_jacobian
    sensor_error_jacobian([1.0, 2.0, 3.0])
    print(json.dumps(compiled))
    sys.exit(0)
from fusion import observability
from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry
profile = load_profile("navigation")
streams = build_streams(read_telemetry(sys.argv[1]), profile, seed=1)[0]
compiled.clear()  # ingest's own kernels (some compile fusion.earth's functions) do not count
result = run_filter(streams, profile, FilterConfig(outages=((300.0, 400.0),)))
observability.fill(result, profile)
print(json.dumps(compiled))
"""


def test_the_stationary_flight_is_at_rest() -> None:
    s = stationary_streams(10.0)
    assert len(s.imu.t) == 1000 and len(s.truth.t) == 1001 and len(s.gnss.t) == 10
    f = s.imu.dvel / s.imu.dt[:, None]
    np.testing.assert_allclose(f[:, 1], 9.80619, atol=2e-3)  # normal gravity at 45 deg, 100 m
    w = np.linalg.norm(s.imu.dtheta / s.imu.dt[:, None], axis=1)
    np.testing.assert_allclose(w, 7.292115e-5, rtol=1e-6)  # the Earth's rate


#: the kernels of both shares and of AFTERWARDS (and the measurement stack the update compiles)
SHARED = (
    "fusion.filter_kernel._aid",
    "fusion.error_model._system_matrix_kernel",
    "fusion.kalman.predict",
    "fusion.strapdown._integrate",
    "fusion.filter_kernel._imu_inverse_into",
    "fusion.filter_kernel._copy2",
    "fusion.measurements.stack",
    "fusion.kalman.update",
    "fusion.error_model._system_matrices_kernel",
    "fusion.error_model._transitions_kernel",
    "fusion.measurements._batch",
)


@pytest.mark.slow  # compiles the filter's kernels once (~45 s)
def test_after_both_shares_a_run_compiles_only_the_loop(synthetic_csv, tmp_path) -> None:
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def compiled_by(mode: str, cache: str) -> list[str]:
        run_env = dict(env, NUMBA_CACHE_DIR=str(tmp_path / cache))
        out = subprocess.run(
            [sys.executable, "-c", PROBE, str(synthetic_csv), mode],
            env=run_env,
            check=True,
            capture_output=True,
            text=True,
            timeout=600,
        )
        return json.loads(out.stdout.splitlines()[-1])

    # the control: on a cold cache the probe sees what is compiled
    assert "fusion.error_model._sensor_error_jacobian_into" in compiled_by("small", "cold")
    second = [sys.executable, "-m", "fusion.warmup", "--share", "second"]
    cache = dict(env, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    subprocess.run(second, env=cache, check=True, timeout=600)
    compiled = compiled_by("full", "numba")
    assert "fusion.filter_kernel.run_epochs" in compiled  # the loop itself: compiled here
    assert [name for name in compiled if name in SHARED] == []  # the rest: from the cache


def test_the_warmup_refuses_an_unknown_share() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "fusion.warmup", "--share", "third"],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0 and "usage" in out.stderr
