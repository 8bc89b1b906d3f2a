"""What a ``replay`` process does before it imports the numerical stack.

**Idle threads that spin.** numba's parallel kernels run on GNU OpenMP and numpy's and SciPy's
linear algebra on OpenBLAS; both keep their worker threads busy-waiting for a while after each
parallel call. Here that wait takes the second core from the thread that has work (numba's
other kernels, the MCAP encoder, the recording's thread): ``(K, 3) @ (3, 3)`` in the IMU
synthesis alone left OpenBLAS spinning beside the quadrature kernel. :func:`quiet_idle_threads`
makes idle OpenMP threads sleep and OpenBLAS single-threaded (replay's matrices have 33 columns
at most, too small for BLAS threads to pay; its parallelism is numba's kernels and its own
threads). Measured with ``replay run il96.csv --outage 2000s`` from the CSV, paired runs on this
2-core machine: IMU synthesis 1.04-1.22 -> 0.62-0.81 s, 1.3 CPU s less in all; the first run
after an install (kernels compiling in a second process) 27.1-27.5 -> 25.8-26.5 s. Every figure
and the MCAP bytes are the same: OpenBLAS's threads share out the rows of a product, not its
sums.

**SciPy's docstring notes.** SciPy (1.15 and newer) rewrites the docstring of every function it
marks with its array-API capabilities while its modules are imported: each one is parsed with
its numpydoc parser (``scipy._lib._docscrape.FunctionDoc``) to append a table to its Notes. For
the modules ingest imports (interpolate, ndimage, sparse, linalg) that is 0.1-0.2 CPU s on this
2-core machine, as much again for ``scipy.stats``, for text no one reads in a command-line
process. :func:`skip_scipy_docstring_notes` lets the decorator keep each docstring as it is.
Nothing else changes: the decorator still registers the capabilities, and every function is the
same object.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys
from types import ModuleType

#: read by GNU OpenMP and OpenBLAS when they load (see the module's docstring); a value set in
#: the environment already is kept
QUIET_THREADS_ENV = {"OMP_WAIT_POLICY": "PASSIVE", "OPENBLAS_NUM_THREADS": "1"}


def quiet_idle_threads() -> None:
    """Idle OpenMP threads sleep, OpenBLAS runs on one thread (see the module's docstring):
    effective in a process that has not loaded numpy or a parallel numba kernel yet, and in
    the processes it starts; a variable the user set is left as it is."""
    for name, value in QUIET_THREADS_ENV.items():
        os.environ.setdefault(name, value)


class _UnparsedDoc(dict):
    """Stands in for ``FunctionDoc(f)`` in SciPy's ``xp_capabilities`` decorator: it takes the
    note appended to ``["Notes"]`` and drops it, and its text is the signature line that the
    decorator cuts off, then the function's own docstring."""

    def __init__(self, f: object, *args: object, **kwargs: object) -> None:
        super().__init__(Notes=[])
        self._doc = getattr(f, "__doc__", None) or ""

    def __str__(self) -> str:
        return "\n" + self._doc


_TARGET = "scipy._lib._array_api"


class _PatchOnImport(importlib.abc.MetaPathFinder):
    """Finds SciPy's array-API module once, the usual way, and installs :class:`_UnparsedDoc`
    in it as soon as it has run (before any module that uses its decorator)."""

    def find_spec(self, name: str, path: object = None, target: object = None):
        if name != _TARGET:
            return None
        sys.meta_path.remove(self)  # one time; and importlib below must not come back here
        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        run = spec.loader.exec_module

        def run_and_install(module: ModuleType) -> None:
            run(module)
            if hasattr(module, "FunctionDoc") and hasattr(module, "xp_capabilities"):
                module.FunctionDoc = _UnparsedDoc

        spec.loader.exec_module = run_and_install
        return spec


def skip_scipy_docstring_notes() -> None:
    """From now on, SciPy's array-API decorator keeps docstrings as they are (see the module's
    docstring). Costs nothing until SciPy is imported, so commands that never need SciPy do not
    import it for this; a SciPy without that decorator, or one imported already, is left as
    it is."""
    if _TARGET not in sys.modules and not any(isinstance(f, _PatchOnImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _PatchOnImport())
