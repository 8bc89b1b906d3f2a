"""What a ``replay`` process does before it imports the numerical stack.

SciPy (1.15 and newer) rewrites the docstring of every function it marks with its array-API
capabilities while its modules are imported: each one is parsed with its numpydoc parser
(``scipy._lib._docscrape.FunctionDoc``) to append a table to its Notes. For the modules ingest
imports (interpolate, ndimage, sparse, linalg) that is 0.1-0.2 CPU s on this 2-core machine,
as much again for ``scipy.stats``, for text no one reads in a command-line process.
:func:`skip_scipy_docstring_notes` lets the decorator keep each docstring as it is. Nothing else
changes: the decorator still registers the capabilities, and every function is the same
object.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from types import ModuleType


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
