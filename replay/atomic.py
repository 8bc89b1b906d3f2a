"""Outputs appear whole or not at all: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from replay.errors import InputError


def refuse_input_as_output(source: str | Path, out: str | Path) -> None:
    """An output is never the input (not even with --force)."""
    if Path(out).resolve() == Path(source).resolve():
        raise InputError(
            "the output would overwrite the input file.",
            "Give another output name with -o; the input is never modified.",
            path=out,
        )


def refuse_existing(target: str | Path, force: bool) -> None:
    """An :class:`InputError` when ``target`` exists and ``force`` is False: outputs are kept
    unless the user says otherwise."""
    target = Path(target)
    if target.exists() and not force:
        raise InputError(
            "the output file exists already.", "Pass --force to overwrite it.", path=target
        )


@contextlib.contextmanager
def atomic_output(target: str | Path, force: bool = True) -> Iterator[Path]:
    """Yield a temporary path; on success rename it onto ``target``, on any failure remove it.

    Parameters
    ----------
    target : path
        The final output file.
    force : bool
        Overwrite an existing ``target``. When False an existing file is an :class:`InputError`.
    """
    target = Path(target)
    refuse_existing(target, force)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
