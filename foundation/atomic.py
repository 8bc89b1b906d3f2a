"""Outputs appear whole or not at all: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator
from pathlib import Path

from foundation.errors import InputError


def refuse_input_as_output(source: str | Path, out: str | Path) -> None:
    """An output is never the input (not even with --force)."""
    if Path(out).resolve() == Path(source).resolve():
        raise InputError(
            "the output would overwrite the input file.",
            "Give another output name with -o; the input is never modified.",
            path=out,
        )


def output_path(given: str | None, default: Path) -> Path:
    """The path of an ``-o``-style option, ``default`` when it is not given; an empty name (an
    unset shell variable) is refused rather than read as the default or as the folder ``.``."""
    if given is None:
        return Path(default)
    if not given.strip():
        raise InputError(
            "the output name is empty.",
            "Give a file name (e.g. -o flight.rrd), or leave the option out for the default.",
        )
    return Path(given)


def refuse_existing(target: str | Path, force: bool) -> None:
    """Check, before any work, that ``target`` can be written: its folder exists and is
    writable, it is not a folder, and it does not exist unless ``force`` (outputs are kept
    unless the user says otherwise). An :class:`InputError` otherwise."""
    target = Path(target)
    folder = target.parent
    if target.is_dir():
        raise InputError(
            "the output is a folder.", "Give a file name, e.g. -o folder/name.rrd.", path=target
        )
    if not folder.resolve().is_dir():
        raise InputError(
            f"the output's folder {str(folder)!r} does not exist.",
            "Create it first, or give another path with -o.",
            path=target,
        )
    if not os.access(folder.resolve(), os.W_OK):
        raise InputError(
            f"the output's folder {str(folder)!r} is not writable.",
            "Give a path in a folder you can write to with -o.",
            path=target,
        )
    if target.exists() and not force:
        raise InputError(
            "the output file exists already.", "Pass --force to overwrite it.", path=target
        )


def _remove_stale(target: Path) -> None:
    """Temporary files of ``target`` left by a process that no longer runs (a SIGKILL, a power
    cut): removed, since nothing else ever will."""
    for tmp in target.parent.glob(f".{target.name}.*.tmp"):
        pid = tmp.name[len(target.name) + 2 : -len(".tmp")]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            with contextlib.suppress(OSError):
                tmp.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def terminate_as_interrupt() -> None:
    """SIGTERM and SIGHUP (a scheduler, ``timeout``, a closed terminal) end the process as
    Ctrl-C does, so that every temporary output is removed on the way out."""

    def handler(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), handler)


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
    _remove_stale(target)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
