"""The start-up hook of the ``replay`` processes (:mod:`replay.startup`)."""

from __future__ import annotations

import subprocess
import sys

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
