"""Geometry tables (casvoice.tract.tables): encodings and separators. A UTF-8 byte-order mark
is accepted; binary, non-UTF-8, UTF-16 and semicolon/tab separated files get a
DataFileError naming the file, the line and the cause."""

from __future__ import annotations

import re

import numpy as np
import pytest

from casvoice.errors import DataFileError
from casvoice.tract import tables
from casvoice.tract.geometry import load, read_csv

TABLE = "# a comment\ns [cm], area [cm^2]\n0, 1\n10, 2\n17, 3\n"


def _write(tmp_path, data: bytes, name="t.csv"):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_utf8_bom_is_accepted(tmp_path):
    plain = read_csv(_write(tmp_path, TABLE.encode(), "plain.csv"))
    bom = read_csv(_write(tmp_path, b"\xef\xbb\xbf" + TABLE.encode(), "bom.csv"))
    assert np.array_equal(bom.s, plain.s) and np.array_equal(bom.area, plain.area)
    # Also without a comment line, where the BOM sits right before the header's 's'.
    t = tables.read_table(_write(tmp_path, b"\xef\xbb\xbfs [m], area [m^2]\n0, 1e-4\n1, 2e-4\n"))
    assert t.area[1] == pytest.approx(2e-4)


def test_crlf_and_non_ascii_comments(tmp_path):
    text = "# [ø] tract, Å\r\ns [m], area [m^2]\r\n0, 1e-4\r\n0.1, 2e-4\r\n"
    g = read_csv(_write(tmp_path, text.encode("utf-8")))
    assert g.length == pytest.approx(0.1)


@pytest.mark.parametrize(
    "text, pattern",
    [
        (
            "s [m];area [m^2]\n0;1e-4\n0.1;2e-4\n",
            r":1: the file uses ';' as separator; "
            r"casvoice expects commas",
        ),
        ("# decimal commas\ns [m];area [m^2]\n0;1,5e-4\n", r":2: the file uses ';' as separator"),
        ("s [m], area [m^2]\n0;1e-4\n", r":2: the file uses ';' as separator"),
        ("s [m]\tarea [m^2]\n0\t1e-4\n0.1\t2e-4\n", r":1: the file uses tabs as separator"),
    ],
)
def test_wrong_separator_is_named(tmp_path, text, pattern):
    p = _write(tmp_path, text.encode())
    with pytest.raises(DataFileError, match=pattern) as info:
        read_csv(p)
    assert str(p) in str(info.value)


def test_tab_after_comma_is_whitespace(tmp_path):
    g = read_csv(_write(tmp_path, b"s [m],\tarea [m^2]\n0,\t1e-4\n0.1,\t2e-4\n"))
    assert g.A_m == pytest.approx(2e-4)


def test_binary_file_is_not_a_text_csv(tmp_path):
    png = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256))
    p = _write(tmp_path, png, "image.csv")
    with pytest.raises(
        DataFileError,
        match=r"image\.csv:1: not a text CSV file \(byte 0 is not "
        r"UTF-8: 0x89\)",
    ):
        read_csv(p)
    with pytest.raises(DataFileError, match="not a text CSV file"):
        load(str(p))


def test_latin1_byte_names_line_and_offset(tmp_path):
    data = "# ok\ns [m], area [m^2]\n# Stimmtrakt für [ø]\n0, 1e-4\n".encode("latin-1")
    offset = data.index(b"\xfc")
    p = _write(tmp_path, data)
    with pytest.raises(
        DataFileError,
        match=rf":3: not a text CSV file \(byte {offset} is not "
        r"UTF-8: 0xfc\)",
    ):
        read_csv(p)


def test_nul_bytes_are_not_text(tmp_path):
    p = _write(tmp_path, b"s [m], area [m^2]\n0, 1e-4\n\x00\x00\x00\x00")
    with pytest.raises(DataFileError, match=r":3: not a text CSV file \(byte 26 is a NUL byte\)"):
        read_csv(p)


def test_utf16_file_says_save_as_utf8(tmp_path):
    p = _write(tmp_path, TABLE.encode("utf-16"))
    with pytest.raises(DataFileError, match=r":1: .*UTF-16.*save it as UTF-8"):
        read_csv(p)


def test_write_table_round_trip_is_utf8(tmp_path):
    g = load("uniform")
    p = g.to_csv(tmp_path / "u.csv", "Ø-like header comment")
    assert p.read_bytes().decode("utf-8").startswith("# Ø-like")
    t = tables.read_table(p)
    assert np.allclose(t.s, g.s) and np.allclose(t.perimeter, g.circumference)
    assert re.search(r"s \[m\],area \[m\^2\]", p.read_text(encoding="utf-8"))
