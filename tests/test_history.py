"""The run's matrix history on disk (:mod:`fusion.history`): the stack as an array, the filter's
history through its sinks bit for bit the held one, and the smoother over it."""

from __future__ import annotations

import numpy as np
import pytest

from fusion.filter import FilterConfig, discard_covariance, run_filter
from fusion.history import DiskStack, RunHistory
from fusion.profile import load_profile
from fusion.smoother import as_result, smooth
from fusion.summary import navigation_nees
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry

PROFILE = load_profile("navigation")


def test_disk_stack_reads_back_what_was_written() -> None:
    rng = np.random.default_rng(0)
    data = rng.normal(size=(23, 4, 4))
    stack = DiskStack(4)
    for a in range(0, 23, 5):  # appended in chunks, the last one short
        stack.append(data[a : a + 5])
    assert len(stack) == 23 and stack.shape == (23, 4, 4)
    assert np.array_equal(np.asarray(stack), data)
    assert np.array_equal(stack[7], data[7]) and np.array_equal(stack[-1], data[-1])
    assert np.array_equal(stack[3:11], data[3:11]) and stack[20:40].shape == (3, 4, 4)
    assert stack[5:5].shape == (0, 4, 4)
    with pytest.raises(IndexError):
        stack[23]
    with pytest.raises(IndexError):
        stack[::2]
    # made with its length, written at any steps (the smoother writes backwards)
    back = DiskStack(4, steps=23)
    for b in range(23, 0, -6):
        back[max(0, b - 6) : b] = data[max(0, b - 6) : b]
    back[0] = data[0]
    assert np.array_equal(np.asarray(back), data)
    with pytest.raises(ValueError):
        back[0:2] = data[0:3]
    stack.close()
    back.close()


@pytest.fixture(scope="module")
def runs(synthetic_csv):
    """The same smoothing run with its history held and on disk."""
    streams = build_streams(read_telemetry(synthetic_csv), PROFILE, seed=3)[0]
    config = FilterConfig(outages=((300.0, 500.0),), keep_transition=True)
    history = RunHistory(config.layout.size)
    on_disk = run_filter(
        streams, PROFILE, config, covariance=history.covariance, transitions=history.transitions
    )
    history.attach(on_disk)
    return run_filter(streams, PROFILE, config), on_disk, streams, config


def test_history_on_disk_is_the_held_one(runs) -> None:
    held, on_disk, _, _ = runs
    assert isinstance(on_disk.filt.covariance, DiskStack)
    assert np.array_equal(np.asarray(on_disk.filt.covariance), held.filt.covariance)
    for name in ("phi", "p_prior"):
        assert np.array_equal(np.asarray(on_disk.transition[name]), held.transition[name])
    assert np.array_equal(on_disk.filt.estimate, held.filt.estimate)


def test_smoothing_the_history_on_disk_gives_the_same_numbers(runs) -> None:
    held, on_disk, _, _ = runs
    a, b = smooth(held), smooth(on_disk)
    assert isinstance(b.covariance, DiskStack)
    assert np.array_equal(a.correction, b.correction)
    assert np.array_equal(a.sigma, b.sigma)
    assert np.array_equal(a.covariance, np.asarray(b.covariance))
    assert np.array_equal(
        navigation_nees(as_result(held, a)), navigation_nees(as_result(on_disk, b))
    )
    # and the smoother's own NEES is the one its covariance gives
    nav = held.filt.layout.navigation
    from fusion.summary import navigation_nees_of

    smr = as_result(held, a)
    want = navigation_nees_of(smr.filt.truth, smr.filt.estimate, a.covariance, nav)
    assert np.array_equal(a.nees, want)


def test_a_run_that_sends_its_covariance_away_needs_a_transitions_sink(runs) -> None:
    _, _, streams, config = runs
    with pytest.raises(ValueError, match="transitions sink"):
        run_filter(streams, PROFILE, config, covariance=discard_covariance)


def test_a_full_disk_is_a_clear_error(monkeypatch) -> None:
    import errno

    from foundation.errors import InputError

    stack = DiskStack(2)

    def full(*args) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr("fusion.history.os.pwrite", full)
    with pytest.raises(InputError, match="No space left on device.*TMPDIR"):
        stack.append(np.zeros((3, 2, 2)))
    stack.close()


def test_a_missing_temporary_folder_is_a_clear_error(tmp_path) -> None:
    from foundation.errors import InputError

    with pytest.raises(InputError, match="could not be written.*TMPDIR"):
        DiskStack(2, folder=str(tmp_path / "missing"))
