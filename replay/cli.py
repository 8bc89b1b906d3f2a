"""The ``replay`` command line: a thin layer over :mod:`replay.commands`."""

from __future__ import annotations

import argparse
import atexit
import contextlib
import importlib
import os
import re
import sys
import threading
import traceback
from pathlib import Path

from foundation.atomic import terminate_as_interrupt
from foundation.errors import InputError
from replay import __version__, options
from replay.options import FILTER_OPTIONS
from replay.startup import quiet_idle_threads, skip_scipy_docstring_notes


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="replay",
        description="Replay flight telemetry through a simulated INS/GNSS and Kalman filter.",
    )
    p.add_argument("--version", action="version", version=f"replay {__version__}")
    p.add_argument("--verbose", action="store_true", help="show tracebacks (for bug reports)")
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp: argparse.ArgumentParser) -> None:
        options.add(sp, "imu", "seed", "columns", "aircraft", "format")
        sp.add_argument("--force", action="store_true", help="overwrite an existing output")
        sp.add_argument("--quiet", action="store_true", help="no progress bars")

    ing = sub.add_parser("ingest", help="telemetry CSV -> 100 Hz truth, IMU and GNSS in MCAP")
    ing.add_argument("input")
    ing.add_argument("-o", "--output", help="MCAP to write (default: beside the input)")
    options.add(ing, "rate")
    common(ing)

    run = sub.add_parser("run", help="ingest (or reuse the MCAP), filter, record a .rrd")
    run.add_argument("input", help="telemetry CSV or an MCAP written by `replay ingest`")
    run.add_argument("-o", "--output", help=".rrd to write (default: beside the input)")
    options.add(run, "outage", "outage_start", *FILTER_OPTIONS)
    run.add_argument(
        "--compare",
        action="store_true",
        help="also run {15, 33} x {theoretical, recommended} and compare",
    )
    run.add_argument("--open", action="store_true", help="open the recording in the viewer")
    run.add_argument(
        "--rebuild", action="store_true", help="ingest anew instead of reusing the cached MCAP"
    )
    common(run)

    cmp = sub.add_parser(
        "compare", help="{15, 33} states x {theoretical, recommended} over N seeded runs"
    )
    cmp.add_argument("input", help="telemetry CSV")
    options.add(
        cmp,
        "outage",
        "outage_start",
        "runs",
        "data_imu",
        "smooth",
        "jobs",
        outage={"help": "GNSS outage length (default 2000s)"},
    )
    cmp.add_argument(
        "--config", action="append", default=[], help="extra configuration TOML (repeatable)"
    )
    cmp.add_argument("-o", "--output", help="CSV, one row per run (default: beside the input)")
    cmp.add_argument("--rrd", help="recording of the runs (default: beside the input)")
    cmp.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786, or local)")
    common(cmp)

    swp = sub.add_parser("sweep", help="a grid of configurations x seeds from a TOML spec")
    swp.add_argument("spec", help="sweep spec TOML (see replay/experiments.py)")
    swp.add_argument("-o", "--output", help="JSON-lines results (default: beside the spec)")
    swp.add_argument("--csv", help="CSV of this sweep's rows (default: beside the results)")
    options.add(swp, "jobs", "chunk")
    swp.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786, or local)")
    swp.add_argument("--fresh", action="store_true", help="discard earlier results, no resume")
    swp.add_argument("--quiet", action="store_true", help="no progress bar")

    cch = sub.add_parser(
        "cache", help="the user cache folder of MCAPs (for inputs on read-only storage)"
    )
    cch.add_argument("--clear", action="store_true", help="remove every cached MCAP")
    rep = sub.add_parser("report", help="the run's summary table from a .rrd alone")
    rep.add_argument("recording")
    rep.add_argument("--json", action="store_true", help="the same figures as JSON, for scripts")
    exp = sub.add_parser(
        "export", help="every series of a run's .rrd as one table (parquet or csv, SI units)"
    )
    exp.add_argument("recording")
    exp.add_argument("-o", "--output", required=True, help="X.parquet or X.csv")
    exp.add_argument("--force", action="store_true", help="overwrite an existing output")
    obs = sub.add_parser(
        "observability", help="observability of 30 sensor/instrument errors on nine motions"
    )
    obs.add_argument("-o", "--output", default="observability.csv", help="CSV of the classes")
    obs.add_argument("--rrd", help=".rrd of the study (default: beside the CSV)")
    options.add(obs, "duration", "states")
    common(obs)
    sens = sub.add_parser(
        "sensitivity", help="radial-error share of each instrument error, free inertial"
    )
    sens.add_argument("-o", "--output", default="sensitivity.csv", help="CSV of the table")
    sens.add_argument("--rrd", help=".rrd with the bar charts (default: beside the CSV)")
    options.add(
        sens, "duration", duration={"default": 2000.0, "help": "autonomous time (default 2000s)"}
    )
    sens.add_argument("--flight", help="telemetry CSV for the flight column (default il96.csv)")
    options.add(sens, "flight_start")
    common(sens)
    req = sub.add_parser(
        "requirements", help="largest instrument errors keeping the horizontal error in a bound"
    )
    options.add(
        req,
        "max_error",
        "duration",
        "runs",
        duration={"default": 2000.0, "help": "autonomous time (default 2000s)"},
        runs={"default": 5, "help": "random-sign verification runs (default 5)"},
    )
    req.add_argument("--motions", default="all", help="comma-separated motion names or numbers")
    req.add_argument("-o", "--output", default="requirements.csv", help="CSV of the result")
    common(req)
    return p


#: each command's module and function, imported only for that command (start-up time)
HANDLERS = {
    "ingest": ("replay.commands", "cmd_ingest"),
    "run": ("replay.commands", "cmd_run"),
    "report": ("replay.commands", "cmd_report"),
    "cache": ("replay.commands", "cmd_cache"),
    "export": ("replay.commands", "cmd_export"),
    "compare": ("replay.experiments", "cmd_compare"),
    "sweep": ("replay.experiments", "cmd_sweep"),
    "observability": ("replay.observability_cmd", "cmd_observability"),
    "sensitivity": ("replay.observability_cmd", "cmd_sensitivity"),
    "requirements": ("replay.observability_cmd", "cmd_requirements"),
}
#: the packages whose numba kernels are compiled on first use and cached beside the code
KERNEL_PACKAGES = ("fusion", "ingest")
#: measured on a fresh install of this machine kind (README), for the notice
FIRST_COMPILE_S = 30


def compile_notice(quiet: bool) -> None:
    """One line while numba compiles the kernels on a fresh install (no cached kernel beside
    the code yet), so that nobody thinks the first run hangs."""
    root = Path(__file__).resolve().parent.parent
    if quiet or any(any((root / p / "__pycache__").glob("*.nbi")) for p in KERNEL_PACKAGES):
        return
    print(
        f"replay: compiling the numba kernels once (~{FIRST_COMPILE_S} s, in two processes); "
        "later runs reuse them.",
        file=sys.stderr,
    )


#: a value that argparse would take for an option because of its leading minus: -5s, -.5
_NEGATIVE_VALUE = re.compile(r"-\.?\d")


def _negative_values_joined(argv: list[str]) -> list[str]:
    """``--outage -5s`` as ``--outage=-5s``: argparse reads a value that starts with a minus
    and is not a bare number as another option ("expected one argument"), so the option's own
    check never said what is wrong with it."""
    out: list[str] = []
    for k, token in enumerate(argv):
        if token == "--":  # the end of the options: the rest is taken as it is
            return out + argv[k:]
        option = out[-1] if out else ""
        if option.startswith("--") and "=" not in option and _NEGATIVE_VALUE.match(token):
            out[-1] = f"{option}={token}"
        else:
            out.append(token)
    return out


def main(argv: list[str] | None = None) -> int:
    quiet_idle_threads()  # before numpy and numba load the libraries that read it
    args = _parser().parse_args(_negative_values_joined(sys.argv[1:] if argv is None else argv))
    terminate_as_interrupt()
    module, name = HANDLERS[args.command]
    skip_scipy_docstring_notes()
    try:
        handler = getattr(importlib.import_module(module), name)
        if args.command not in ("report", "cache", "export"):
            compile_notice(getattr(args, "quiet", False))
        return handler(options.validate(args))
    except InputError as exc:
        if args.verbose:
            traceback.print_exc()
        print(f"replay: {exc.paragraph()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("replay: interrupted; no partial output was left.", file=sys.stderr)
        return 130


def entry() -> None:
    """The ``replay`` command: :func:`main`, then the process ends without Python's teardown
    of every module and object of the run (0.25-0.35 s after ``replay run il96.csv``; every
    output is closed by then). The exit handlers still run and the streams are flushed; a
    command that left a thread running exits the usual way, which waits for it."""
    code = main()
    if threading.active_count() > 1:
        sys.exit(code)
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError):  # a closed pipe (| head): nothing left to say
            stream.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
