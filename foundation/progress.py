"""Progress bars per stage and closing summary tables (rich), quiet when asked."""

from __future__ import annotations

import contextlib
import resource
import sys
import time
from collections.abc import Iterator

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

#: written to a file or a pipe, rich would assume 80 columns and cut numbers to "284…"
console = Console(stderr=True, width=None if sys.stderr.isatty() else 200)


class Stages:
    """A progress display with one bar per stage; records each stage's wall time."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet or not sys.stderr.isatty()
        self.timings: dict[str, float] = {}
        self.peak_mb: dict[str, float] = {}
        self._progress = Progress(
            TextColumn("{task.description:<22}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            disable=self.quiet,
            transient=False,
        )

    def __enter__(self) -> Stages:
        self._progress.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self._progress.__exit__(*exc)

    @contextlib.contextmanager
    def stage(self, name: str, total: int = 1) -> Iterator[callable]:
        """A bar for ``name``; yields ``advance(n=1)``; the stage's time goes to ``timings``."""
        task = self._progress.add_task(name, total=total)
        t0 = time.perf_counter()

        def advance(n: int = 1) -> None:
            self._progress.advance(task, n)

        try:
            yield advance
        finally:
            self._progress.update(task, completed=total)
            self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0
            # the process's peak resident memory so far (MB): the peak of the stages up to here
            self.peak_mb[name] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def table(title: str, columns: list[str], rows: list[list[object]]) -> Table:
    """A rich table with right-aligned numeric columns."""
    tab = Table(title=title, title_justify="left")
    for i, col in enumerate(columns):
        tab.add_column(col, justify="left" if i == 0 else "right")
    for row in rows:
        tab.add_row(*[str(c) for c in row])
    return tab
