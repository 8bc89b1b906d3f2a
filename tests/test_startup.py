"""The start-up hook of the ``replay`` processes (:mod:`replay.startup`)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from replay.startup import QUIET_THREADS_ENV

_PROBE = """
import sys
from replay.startup import skip_scipy_docstring_notes, _UnparsedDoc
skip_scipy_docstring_notes()
assert "scipy" not in sys.modules  # nothing imported until SciPy is
import scipy.stats
from scipy._lib import _array_api
assert _array_api.FunctionDoc is _UnparsedDoc
doc = scipy.stats.binomtest.__doc__
assert doc.startswith("Perform a test that the probability of success is p."), doc[:80]
assert "Array API Standard Support" not in doc  # the note that is no longer made
assert abs(scipy.stats.binomtest(7, 20).pvalue - 0.26317596435546875) < 1e-15
"""


def test_scipy_keeps_its_docstrings_unparsed_and_works() -> None:
    # a process of its own: this one may have imported SciPy already
    run = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_without_the_hook_scipy_adds_the_note() -> None:
    # the hook must stay needed: SciPy still parses and extends its docstrings
    probe = (
        "import scipy.stats; assert 'Array API Standard Support' in scipy.stats.binomtest.__doc__"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def _threads_probe(command: str) -> str:
    """Python that runs ``replay`` with ``command`` in this process, then prints the OpenMP
    wait policy it left in the environment and numpy's OpenBLAS thread count."""
    return f"""
import os
from replay.cli import main
main({command!r}.split())
from fusion.blas_threads import _openblas
handle = _openblas()
print(os.environ.get("OMP_WAIT_POLICY"), int(handle[1]()) if handle else "no-openblas")
"""


def _run(probe: str, **env: str) -> list[str]:
    clean = {k: v for k, v in os.environ.items() if k not in QUIET_THREADS_ENV} | env
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=clean)
    assert run.returncode == 0, run.stderr
    out = run.stdout.split()
    if out[-1:] == ["no-openblas"]:
        pytest.skip("numpy here is not linked with its bundled OpenBLAS")
    return out


def test_replay_processes_quiet_their_idle_threads() -> None:
    # a command that loads numpy (and fails on its input): the settings were made before
    # numpy's OpenBLAS read them, so it runs on one thread (its default here is one per core)
    assert _run(_threads_probe("run missing.csv")) == ["PASSIVE", "1"]


def test_a_thread_setting_of_the_user_is_kept() -> None:
    user = {"OMP_WAIT_POLICY": "ACTIVE", "OPENBLAS_NUM_THREADS": "2"}
    out = _run(_threads_probe("run missing.csv"), **user)
    assert out == ["ACTIVE", "2"]


def test_the_run_tables_are_printed_without_pandas() -> None:
    # `replay run` reusing its MCAP needs no pandas; the summary's tables once imported it
    # (with the recording reader) at the very end of the run: 0.3 s
    probe = (
        "import sys, replay.commands, recordings.report\n"
        "from replay.commands import print_figures\n"
        "print('pandas' in sys.modules)\n"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["False"]


def _run_probe(args: list[str]) -> tuple[list[str], str]:
    """``replay`` with ``args`` in a fresh interpreter: (its exit code and whether pandas was
    imported, as printed; its stderr)."""
    probe = (
        "import sys\nfrom replay.cli import main\n"
        f"code = main({args!r})\n"
        "print(code, 'pandas' in sys.modules)\n"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return run.stdout.split()[-2:], run.stderr


def test_runs_from_a_plain_csv_and_reusing_its_mcap_import_no_pandas(
    synthetic_csv, tmp_path
) -> None:
    # a table of plain numbers is read without pandas (ingest.csv_table.read_table: 0.25 s
    # of every run from a CSV); pyarrow's first conversion of a list imported pandas in the
    # recording's thread (0.3 s and 45 MB); the run settles pyarrow's look for it without pandas
    flight = tmp_path / "flight.csv"
    flight.write_bytes(synthetic_csv.read_bytes())
    first = ["run", str(flight), "--outage", "120s", "--quiet"]
    assert _run_probe(first)[0] == ["0", "False"]
    out, stderr = _run_probe(first + ["-o", str(tmp_path / "again.rrd")])
    assert out == ["0", "False"], stderr
    assert "reused" in stderr
    # the recording made that way reads back: the same figures as the first one
    from recordings.report import read_figures

    assert read_figures(tmp_path / "again.rrd")[0] == read_figures(flight.with_suffix(".rrd"))[0]
