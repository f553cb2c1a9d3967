"""Numbers as files write them: every reader and option takes these, and refuses what only Python's
float() and int() would take."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rgbd_mcl._validate import decimal, whole_number
from rgbd_mcl.cli import main
from rgbd_mcl.errors import DatasetError, MapFormatError
from rgbd_mcl.map.io import read_map
from rgbd_mcl.trajectory import read_tum


@pytest.mark.parametrize("word, value", [("12", 12.0), ("-1.5", -1.5), (".5", 0.5), ("1.", 1.0), ("+2e-3", 0.002),
                                         ("1E5", 1e5)])
def test_decimal_takes_what_files_write(word, value):
    assert decimal(word) == value


@pytest.mark.parametrize("word", ["1_05.3", " 1", "1 ", "\u0661\u0662", "\uff11", "0x10", "1e", "--1", "", "1,5"])
def test_decimal_refuses_what_only_python_takes(word):
    with pytest.raises(ValueError, match="not a decimal number"):
        decimal(word)


@pytest.mark.parametrize("word", ["1_0", " 10", "\u0661", "1.0", "+", "0b1"])
def test_whole_number_refuses_separators_padding_and_other_digits(word):
    with pytest.raises(ValueError, match="not a whole number"):
        whole_number(word)


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_decimal_reads_back_every_float_repr(x):
    assert decimal(repr(x)) == x


def test_a_tum_file_with_a_digit_separator_is_refused(tmp_path: Path):
    path = tmp_path / "poses.txt"
    path.write_text("0 1_05.3 0 0 0 0 0 1\n")
    with pytest.raises(DatasetError, match="poses.txt:1: non-numeric value"):
        read_tum(path)


@pytest.mark.parametrize("suffix, text", [
    (".ply", ("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
             "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n1_05.3 0 0 1 2 3\n")),
    (".pcd", ("VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\n"
             "DATA ascii\n1_05.3 0 0\n")),
])
def test_an_ascii_map_with_a_digit_separator_is_refused(tmp_path: Path, suffix, text):
    path = tmp_path / f"map{suffix}"
    path.write_text(text)
    with pytest.raises(MapFormatError, match="'_' in a number"):
        read_map(path, allow_no_color=True)
    assert np.isfinite(read_map(_plain(path, text), allow_no_color=True).xyz).all()


def _plain(path: Path, text: str) -> Path:
    plain = path.with_name("plain" + path.suffix)
    plain.write_text(text.replace("1_05.3", "105.3"))
    return plain


def test_an_option_with_a_digit_separator_is_refused(capsys):
    assert main(["bench", "threads", "--particles", "1_000"]) == 2
    assert "1_000" in capsys.readouterr().err
