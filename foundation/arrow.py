"""pyarrow in a process that does not need pandas.

pyarrow's first conversion of a Python list, and its CSV reader's first table, ask whether
pandas is installed by importing it: 0.25-0.4 s and 45 MB in a ``replay run`` that uses no
pandas otherwise (one reusing its MCAP, or reading a table of plain numbers,
:func:`ingest.csv_table.read_table`). :func:`settle_arrow_without_pandas` lets pyarrow look
once with pandas out of reach.
"""

from __future__ import annotations

import importlib.abc
import sys


class _PandasOutOfReach(importlib.abc.MetaPathFinder):
    """Makes ``import pandas`` fail, for as long as it is first on ``sys.meta_path``."""

    def find_spec(self, name, path=None, target=None):  # noqa: ANN001, ANN201
        if name == "pandas":
            raise ModuleNotFoundError("pandas is out of reach here", name=name)
        return None


def settle_arrow_without_pandas() -> None:
    """Give pyarrow its answer "no pandas" without importing pandas, if nothing has yet.

    pyarrow's first conversion of a Python list (rerun makes them from the blueprint on)
    asks whether pandas is installed by importing it (in ``replay run`` reusing its MCAP,
    0.3-0.4 s of the recording's thread holding the GIL beside the filter's start). pyarrow
    asks once and keeps the answer for that question (is this argument a pandas object?),
    which nothing recorded or read is; its explicit pandas conversions (``Table.from_pandas``,
    ``to_pandas``) still import pandas when called. Call it on the main thread before other
    threads use pyarrow: pandas is out of reach of every thread while pyarrow looks.
    """
    if "pandas" in sys.modules:
        return
    import pyarrow as pa

    finder = _PandasOutOfReach()
    sys.meta_path.insert(0, finder)
    try:
        pa.array([0])  # pyarrow's look: pandas not found
    finally:
        sys.meta_path.remove(finder)
