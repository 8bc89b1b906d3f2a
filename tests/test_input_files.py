"""foundation.input_files: every way a user's file fails to be read is one paragraph naming it."""

from __future__ import annotations

import pytest

from foundation.errors import InputError
from foundation.input_files import read_toml, refuse_unknown


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda p: None, "does not exist"),
        (lambda p: p.mkdir(), "is a folder"),
        (lambda p: p.write_bytes(b"a = '\xff\xfe'\n"), "is not text (UTF-8)"),
        (lambda p: p.write_text("ok = 1\nbad = \n"), "is not valid TOML"),
    ],
    ids=["missing", "folder", "binary", "syntax"],
)
def test_unreadable_files_are_one_paragraph(tmp_path, make, expected):
    path = tmp_path / "spec.toml"
    make(path)
    with pytest.raises(InputError) as info:
        read_toml(path, "the sweep spec")
    text = info.value.paragraph()
    assert str(path) in text and expected in text and "\n" not in text


def test_syntax_error_names_line_and_column(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text("[columns]\nlat_deg = 'Lat'\nalt_m = \n")
    with pytest.raises(InputError) as info:
        read_toml(path, "the column map", "Fix it.")
    assert info.value.where == "line 3, column 9" and info.value.fix == "Fix it."


def test_read_back(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text('seeds = 3\n[defaults]\noutage = "2000s"\n')
    assert read_toml(path, "the file") == {"seeds": 3, "defaults": {"outage": "2000s"}}


def test_unknown_keys_named_with_a_suggestion():
    refuse_unknown({"states": 33}, ("states", "tuning"), path=None)  # all known: no error
    with pytest.raises(InputError) as info:
        refuse_unknown({"tunning": 1, "zzz": 2}, ("states", "tuning"), path=None, where="[a]")
    what = info.value.what
    assert "'tunning', 'zzz' in [a]" in what and "did you mean 'tuning'" in what
    assert "states, tuning" in info.value.fix
