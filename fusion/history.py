"""A run's matrix history on disk, for the smoother: memory that does not grow with the flight.

The RTS smoother needs, for every filter step, the posterior covariance, the transition and the
prior covariance (:mod:`fusion.smoother`), and it makes a smoothed covariance of its own: four
(S, n, n) stacks, 31 MB each per flight-hour with 33 states (2.9 GB for a 24 h flight). A
:class:`DiskStack` keeps such a stack in an anonymous temporary file in the temporary folder
(``$TMPDIR``, else /tmp; deleted when closed or when the process ends) and reads it back a
range of steps at a time with ``pread``; it is never mapped, so what it holds counts in the
page cache, not in the process's memory (unless the temporary folder is itself in memory, a
tmpfs: then set ``TMPDIR`` to a folder on a disk).
:class:`RunHistory` is the three stacks the filter fills, through its sinks
(:data:`fusion.filter.CovarianceSink`, :data:`fusion.filter.TransitionSink`).
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
from numpy.typing import NDArray

from foundation.errors import InputError


class DiskStack:
    """(S, n, n) float64 matrices, one per filter step, in a temporary file.

    Filled in step order with :meth:`append`, or at any steps (``stack[a:b] = block``) when
    made with its length; read as arrays: ``stack[k]`` (n, n), ``stack[a:b]`` (b - a, n, n),
    ``np.asarray(stack)`` all of it. ``len``, ``shape``, ``ndim`` and ``dtype`` as an array's.
    """

    dtype = np.dtype(np.float64)
    ndim = 3

    def __init__(self, n: int, steps: int = 0, folder: str | None = None) -> None:
        self._folder = folder or tempfile.gettempdir()
        self._n, self._len = n, 0
        self._step_bytes = n * n * self.dtype.itemsize
        try:
            self._file = tempfile.TemporaryFile(dir=self._folder)
            if steps:
                os.ftruncate(self._file.fileno(), steps * self._step_bytes)
                self._len = steps
        except OSError as exc:
            raise self._unwritable(exc) from None

    def __len__(self) -> int:
        return self._len

    @property
    def shape(self) -> tuple[int, int, int]:
        return (self._len, self._n, self._n)

    def append(self, block: NDArray) -> None:
        """Add ``block`` (C, n, n) after the last step."""
        start = self._len
        self._len += len(block)
        self[start : self._len] = block

    def _range(self, key: int | slice) -> tuple[int, int, bool]:
        if isinstance(key, slice):
            start, stop, step = key.indices(self._len)
            if step != 1:
                raise IndexError("a DiskStack is read in ranges of consecutive steps")
            return start, max(start, stop), False
        k = int(key) + (self._len if int(key) < 0 else 0)
        if not 0 <= k < self._len:
            raise IndexError(f"step {key} of a stack of {self._len}")
        return k, k + 1, True

    def __getitem__(self, key: int | slice) -> NDArray:
        start, stop, single = self._range(key)
        nbytes, offset = (stop - start) * self._step_bytes, start * self._step_bytes
        out = np.empty((stop - start, self._n, self._n))
        view = memoryview(out.reshape(-1)).cast("B")
        done = 0
        while done < nbytes:  # pread may return less than asked for
            got = os.preadv(self._file.fileno(), [view[done:]], offset + done)
            if got <= 0:
                raise OSError(f"the history file ended at byte {offset + done}")
            done += got
        return out[0] if single else out

    def __setitem__(self, key: int | slice, block: NDArray) -> None:
        start, stop, single = self._range(key)
        data = np.ascontiguousarray(block, dtype=self.dtype)
        if data.shape != ((self._n, self._n) if single else (stop - start, self._n, self._n)):
            raise ValueError(f"a block of shape {data.shape} for steps {start}..{stop - 1}")
        view = memoryview(data.reshape(-1)).cast("B")
        done = 0
        try:
            while done < len(view):
                offset = start * self._step_bytes + done
                done += os.pwrite(self._file.fileno(), view[done:], offset)
        except OSError as exc:  # a full disk
            raise self._unwritable(exc) from None

    def _unwritable(self, exc: OSError) -> InputError:
        """The error of a temporary folder that cannot take the history: where, and what to do."""
        return InputError(
            f"the run's covariance history could not be written to a temporary file in "
            f"{self._folder} ({exc.strerror}).",
            f"Free space there or set TMPDIR to a folder with room: the smoother needs "
            f"{4 * self._step_bytes * 3600 / 1e6:.0f} MB per flight-hour.",
        )

    def __array__(self, dtype=None, copy=None) -> NDArray:
        whole = self[0 : self._len]
        return whole if dtype is None else whole.astype(dtype)

    def close(self) -> None:
        self._file.close()


class RunHistory:
    """The posterior covariance, transition and prior covariance of every filter step, on disk,
    filled by the filter through :meth:`covariance` and :meth:`transitions` (its sinks), in step
    order, segment after segment; :meth:`attach` puts them into the run's result."""

    def __init__(self, n: int, folder: str | None = None) -> None:
        self.posterior, self.phi, self.prior = (DiskStack(n, folder=folder) for _ in range(3))

    def covariance(self, t: NDArray, p: NDArray) -> None:
        """:data:`fusion.filter.CovarianceSink`."""
        self.posterior.append(p)

    def transitions(self, t: NDArray, phi: NDArray, prior: NDArray) -> None:
        """:data:`fusion.filter.TransitionSink`."""
        self.phi.append(phi)
        self.prior.append(prior)

    def attach(self, result) -> None:
        """``result.filt.covariance`` and ``result.transition`` from this history."""
        if not len(self.posterior) == len(self.phi) == len(result.t):
            raise ValueError(
                f"the history holds {len(self.posterior)} steps, the run {len(result.t)}"
            )
        result.filt.covariance = self.posterior
        result.transition = {"phi": self.phi, "p_prior": self.prior}

    def close(self) -> None:
        for stack in (self.posterior, self.phi, self.prior):
            stack.close()
