"""The reader in pieces (``parse/pieces.py``) gives the whole-file reader's toolpath,
messages and errors, whatever the pieces."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from postproc.diagnostics import Diagnostics, UserError
from postproc.parse import read_toolpath
from postproc.parse.pieces import PieceLines

from helpers import SAMPLES, every_corpus_file, need_corpus


def _read(path: Path, piece_bytes: int | None, **options):
    """(toolpath or the error's text, the messages)."""
    diag = Diagnostics(quiet=True)
    try:
        toolpath = read_toolpath(path, diag=diag, piece_bytes=piece_bytes, **options)
    except UserError as err:
        return err.format(), diag.messages
    return toolpath, diag.messages


def _assert_same(path: Path, piece_bytes: int, **options) -> None:
    whole, whole_messages = _read(path, None, **options)
    got, messages = _read(path, piece_bytes, **options)
    assert messages == whole_messages
    if isinstance(whole, str):
        assert got == whole
        return
    for f in dataclasses.fields(whole):
        a, b = getattr(whole, f.name), getattr(got, f.name)
        if isinstance(a, np.ndarray):
            assert a.dtype == b.dtype and a.shape == b.shape, f.name
            assert np.array_equal(a, b, equal_nan=True), f.name
        else:
            assert a == b, f.name


def _files() -> list[Path]:
    return sorted(SAMPLES.glob("*.cls")) + every_corpus_file()


@pytest.mark.parametrize("piece_bytes", [13, 700])
def test_every_sample_and_corpus_file_reads_the_same_in_pieces(piece_bytes):
    files = _files()
    if len(files) <= 3:
        need_corpus()
    for path in files:
        _assert_same(path, piece_bytes)
        _assert_same(path, piece_bytes, policy="lenient")


ODD_FILES = {
    "crlf": b"UNITS/MM\r\nFEDRAT/100\r\nGOTO/1,2,3\r\nGOTO/4,5,6\r\nGOTO/7,8,9\r\n",
    "lone-cr": b"FEDRAT/100\rGOTO/1,2,3\rGOTO/4,5,6\r",
    "latin-1 comment": b"PPRINT/ \xe9bauche\nFEDRAT/100\nGOTO/1,2,3\nGOTO/4,5,6\n",
    "utf-8 comment": "PPRINT/ ébauche\nFEDRAT/100\nGOTO/1,2,3\nGOTO/4,5,6\n".encode(),
    "continued lines": b"FEDRAT/100\nGOTO/1,$\n2,$\n3\nGOTO/4,5,$\n6\nGOTO/7,8,9\n",
    "ends in a continuation": b"FEDRAT/100\nGOTO/1,2,3\nGOTO/4,$\n",
    "arc left open": b"FEDRAT/100\nGOTO/10,0,0\nCIRCLE/0,0,0,0,0,1,10\n",
    "bad statement late": b"FEDRAT/100\n" + b"GOTO/1,2,3\n" * 40 + b"GOTO/1,,3\n",
    "unknown word late": b"FEDRAT/100\n" + b"GOTO/1,2,3\n" * 40 + b"FOOBAR/7\nGOTO/4,5,6\n",
    "feed in inches late": b"GOTO/1,2,3\n" * 30 + b"FEDRAT/IPM,10\nGOTO/4,5,6\n",
    "no moves": b"FEDRAT/100\nSPINDL/1000\n",
    "empty": b"",
}


@pytest.mark.parametrize("name", sorted(ODD_FILES))
@pytest.mark.parametrize("piece_bytes", [1, 9, 64])
def test_odd_files_read_the_same_in_pieces(name, piece_bytes, tmp_path):
    path = tmp_path / "odd.cls"
    path.write_bytes(ODD_FILES[name])
    for options in ({}, {"policy": "lenient"}, {"policy": "strict"}):
        _assert_same(path, piece_bytes, **options)


def test_piece_lines_index_by_the_files_line():
    lines = PieceLines(["c", "d"], 2)
    assert len(lines) == 4
    assert lines[2] == "c" and lines[3] == "d" and lines[-1] == "d"
    assert lines[0] == ""  # an earlier piece's line
    assert lines[1:4] == ["c", "d"] and lines[3:] == ["d"]
    with pytest.raises(IndexError):
        lines[4]
