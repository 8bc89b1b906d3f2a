"""Reading the files users give: telemetry and logs as bytes, their TOML files (profiles,
column maps, sweep specs, configs) as documents.

Every way such a file can fail to be read is one :class:`~foundation.errors.InputError` that
names the file (and for a TOML syntax error the line and column); a key the file's format does
not know is refused with the keys it does know.
"""

from __future__ import annotations

import difflib
import re
import tomllib
from collections.abc import Iterable
from pathlib import Path

from foundation.errors import InputError

_POSITION = re.compile(r"at line (\d+), column (\d+)")


def read_bytes(path: Path, what: str) -> bytes:
    """The bytes of the input file ``path``.

    Parameters
    ----------
    path : the file
    what : what the file is, for the message ("the log file", "the profile")

    Raises
    ------
    InputError
        Missing, a folder, or unreadable.
    """
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise InputError(
            f"{what} does not exist.", "Check the path and the name.", path=path
        ) from None
    except IsADirectoryError:
        raise InputError(f"{what} is a folder.", "Give the file inside it.", path=path) from None
    except OSError as exc:
        raise InputError(
            f"{what} cannot be read ({exc.strerror or exc}).",
            "Check that it is a readable file.",
            path=path,
        ) from None


def read_toml(path: Path, what: str, syntax_fix: str = "Fix the syntax.") -> dict:
    """The TOML document at ``path``, read as UTF-8.

    Parameters
    ----------
    path : the file
    what : what the file is, for the message ("the profile", "the column map")
    syntax_fix : the fix offered for a syntax error

    Raises
    ------
    InputError
        Missing, a folder, unreadable (:func:`read_bytes`), not UTF-8 text, or not valid TOML.
    """
    try:
        text = read_bytes(path, what).decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(
            f"{what} is not text (UTF-8).", "Give the TOML file, saved as UTF-8.", path=path
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _POSITION.search(str(exc))
        raise InputError(
            f"{what} is not valid TOML ({exc}).",
            syntax_fix,
            path=path,
            where=f"line {m[1]}, column {m[2]}" if m else None,
        ) from None


def refuse_unknown(
    given: Iterable[str],
    known: Iterable[str],
    *,
    path: Path | None,
    where: str | None = None,
    example: str = "",
) -> None:
    """An :class:`InputError` naming the keys of ``given`` that are not ``known``, if any.

    ``where`` places them in the file (a section, a table); ``example`` is added to the fix.
    """
    known = list(known)
    unknown = sorted(set(given) - set(known))
    if not unknown:
        return
    place = f" in {where}" if where else ""
    close = difflib.get_close_matches(unknown[0], known, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise InputError(
        f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}"
        f"{place}{hint}.",
        f"Known keys{place}: {', '.join(known)}." + (f" For example\n{example}" if example else ""),
        path=path,
    )
