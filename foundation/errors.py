"""User-facing errors: one clear paragraph, never a traceback."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """A problem with what the user gave us (a file, a column, an option).

    Parameters
    ----------
    what : str
        What is wrong, in one sentence.
    fix : str
        What the user can do about it.
    path : str or Path, optional
        The file concerned.
    where : str, optional
        The line, column or field concerned (e.g. ``"line 12"``, ``"column 'lat_deg'"``).
    """

    def __init__(
        self, what: str, fix: str, path: str | Path | None = None, where: str | None = None
    ) -> None:
        self.what, self.fix, self.path, self.where = what, fix, path, where
        super().__init__(self.paragraph())

    def paragraph(self) -> str:
        head = ""
        if self.path is not None:
            head = f"{self.path}"
            if self.where:
                head += f", {self.where}"
            head += ": "
        elif self.where:
            head = f"{self.where}: "
        return f"{head}{self.what} {self.fix}".strip()
