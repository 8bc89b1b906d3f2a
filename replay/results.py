"""The result files of an experiment: the JSON-lines log of finished runs and the CSV.

Results stream to a JSON-lines file, one row per finished run, each appended with a single
``write`` on an ``O_APPEND`` descriptor and fsynced; a torn last line (an interrupted write)
is cut off when the file is reopened. All columns but ``time_*`` are reproducible bit for bit
from the seeds.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from foundation.errors import InputError

#: result columns that describe a run's configuration -> the attribute of its ``RunConfig``
CONFIG_COLUMNS = {
    "label": "label",
    "states": "states",
    "tuning": "tuning",
    "q_scale": "q_scale",
    "r_scale": "r_scale",
    "p0_scale": "p0_scale",
    "imu": "imu",
    "data_imu": "data_profile",
    "open_loop": "open_loop",
    "baro": "baro",
    "smooth": "smooth",
    "outage_s": "outage",
}
#: result columns of the first outage -> the attribute of :class:`fusion.summary.OutageFigures`
OUTAGE_FIGURES = {
    "outage_start_s": "start_s",
    "outage_end_s": "end_s",
    "radial_end_m": "radial_end_m",
    "radial_max_m": "radial_max_m",
    "radial_rms_m": "radial_rms_m",
    "sigma_end_m": "sigma_end_m",
}
#: result columns of the smoother in the first outage -> the key of
#: :func:`fusion.smoother.outage_comparison`'s row
SMOOTH_FIGURES = {
    f"smooth_{figure}": f"smoother_{figure}"
    for figure in ("radial_end_m", "radial_max_m", "radial_rms_m", "sigma_end_m", "sigma_max_m")
}
#: columns of the result files, in order (``time_*`` are wall-clock and not reproducible)
COLUMNS = [
    "key",
    "label",
    "seed",
    "status",
    *(column for column in CONFIG_COLUMNS if column != "label"),
    *OUTAGE_FIGURES,
    "rms_horizontal_m",
    "rms_up_m",
    "rms_velocity_horizontal_mps",
    "nees_mean",
    "nees_in_band",
    *SMOOTH_FIGURES,
    "smooth_nees_mean",
    "error",
    "time_ingest_s",
    "time_filter_s",
    "time_smooth_s",
    "time_ingest_cpu_s",
    "time_filter_cpu_s",
]


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _json_value(v.item())
    return v


class ResultLog:
    """A JSON-lines file of finished runs, appended one whole line at a time."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def read(self) -> list[dict]:
        """The complete rows in the file (a torn last line is ignored)."""
        if not self.path.exists():
            return []
        rows = []
        with self.path.open("rb") as f:
            for line in f:
                if not line.endswith(b"\n"):
                    break
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError:
                    continue
        return rows

    def repair(self) -> None:
        """Cut a torn last line (left by a write that was interrupted)."""
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    @contextlib.contextmanager
    def exclusive(self) -> Iterator[None]:
        """Hold ``<results>.lock`` (flock) so that two sweeps never append to one file."""
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        with lock.open("w") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise InputError(
                    "another sweep is writing these results now.",
                    "Wait for it to finish, or give this one another --output.",
                    path=self.path,
                ) from None
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def append(self, row: dict) -> None:
        clean = {k: _json_value(v) for k, v in row.items() if not k.startswith("_")}
        line = (json.dumps(clean, sort_keys=True, allow_nan=False) + "\n").encode()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)


def _csv_value(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else "nan"
    return str(v)


def write_csv(path: str | Path, rows: list[dict], force: bool = True) -> Path:
    """The rows in :data:`COLUMNS` order (floats with full precision), written atomically."""
    from foundation.atomic import atomic_output

    with atomic_output(path, force=force) as tmp, tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for row in rows:
            w.writerow([_csv_value(row.get(c)) for c in COLUMNS])
    return Path(path)
