"""The bulk paths of the reader give exactly what lark gives (issue 10).

MOVARC/CIRCLE lines of a GOTO run converted as arrays (``fastlane.arc_text``), pass-through
and coolant statements inside runs, the statement caches and the lark-free text statements:
checked against the grammar line by line (generated lines, good and bad) and file by file
(``fast_lane=False`` sends every statement through lark), and on the corpus, where the bulk
paths must actually be taken (else the comparison would prove nothing).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from postproc.parse import fastlane
from postproc.parse import statements as st
from postproc.parse.grammar import StatementCache, StatementError, StatementParser, clear_caches
from postproc.parse.reader import _read_text
from tests.test_parse_fastlane import _BAD_NUMBER, _GOOD_NUMBER, _compare_files, bits, corpus_files

LARK = StatementParser(fast=False)


def lark_record(line: str):
    """The grammar's record of ``line`` (or its StatementError; a line with blank-separated
    items, which the grammar reads with a warning, as "blanks")."""
    try:
        stmt = LARK.parse(line.rstrip(), 1)
    except StatementError as err:
        return err
    return "blanks" if LARK.blank_separated else stmt


_NUM = hs.one_of(_GOOD_NUMBER, _GOOD_NUMBER, _GOOD_NUMBER, _GOOD_NUMBER, _BAD_NUMBER)
_SP = hs.sampled_from(["", "", "", " ", "\t"])
_ANGLE = hs.sampled_from(["ANGLE", "ANGLE", "ANGLE", " ANGLE ", "angle", "+ANGLE", "ANGLE1",
                          "1ANGLE", "ANGLEANGLE", "ANGLE ANGLE", "-ANGLE", "ANGL", "'ANGLE'"])


@hs.composite
def movarc_lines(draw):
    nums = [draw(_NUM) for _ in range(draw(hs.sampled_from([7, 7, 7, 6, 8])))]
    fields = [*nums, draw(_ANGLE), draw(_NUM)]
    if draw(hs.integers(0, 9)) == 0:  # the word somewhere else
        k = draw(hs.integers(0, len(fields) - 1))
        fields[k], fields[-2] = fields[-2], fields[k]
    sep = [draw(_SP) + "," + draw(_SP) for _ in fields[1:]]
    head = draw(hs.sampled_from(["MOVARC/", "MOVARC/", "MOVARC /", "MOVARC/ "]))
    tail = draw(hs.sampled_from(["", "", " ", ","]))
    return head + fields[0] + "".join(s + f for s, f in zip(sep, fields[1:], strict=True)) + tail


@hs.composite
def circle_lines(draw):
    count = draw(hs.sampled_from([6, 7, 11, 6, 7, 11, 5, 8]))
    fields = [draw(_NUM) for _ in range(count)]
    if draw(hs.integers(0, 5)) == 0:
        fields.append(draw(hs.sampled_from(["CLW", "CCLW", "TIMES,2", "FOO", "clw"])))
    sep = [draw(_SP) + "," + draw(_SP) for _ in fields[1:]]
    head = draw(hs.sampled_from(["CIRCLE/", "CIRCLE/", "CIRCLE /"]))
    return head + fields[0] + "".join(s + f for s, f in zip(sep, fields[1:], strict=True))


def _check_arc_batch(lines: list[str]) -> bool:
    """arc_text on ``lines`` (one word) against the grammar's record of each line; True if
    the bulk path took them."""
    got = fastlane.arc_text("\n".join(lines), len(lines))
    refs = [lark_record(x) for x in lines]
    if got is None:
        return False
    assert "blanks" not in refs, lines
    values, counts, angles = got
    for k, ref in enumerate(refs):
        if isinstance(ref, st.Movarc):
            assert counts[k] == 7 and bits(values[k]) == bits(ref.values), lines[k]
            assert bits([angles[k]]) == bits([ref.angle]), lines[k]
        else:
            assert isinstance(ref, st.Circle), (lines[k], ref)
            assert ref.words == () and ref.times is None, lines[k]
            n = len(ref.values)
            assert counts[k] == n and n in (6, 7, 11), lines[k]
            assert bits(values[k, :min(n, 7)]) == bits(ref.values[:7]), lines[k]
            assert np.isnan(values[k, n:]).all()
    return True


@settings(max_examples=400, deadline=None)
@given(lines=hs.lists(movarc_lines(), min_size=1, max_size=4))
def test_generated_movarc_lines_bulk_equals_grammar(lines):
    took = _check_arc_batch(lines)
    refs = [lark_record(x) for x in lines]
    canonical = all(isinstance(r, st.Movarc) and x.startswith("MOVARC/")
                    and x.replace(" ", "").replace("\t", "").split(",")[7:8] == ["ANGLE"]
                    for x, r in zip(lines, refs, strict=True))
    if canonical:
        assert took, lines  # every plain MOVARC is taken in bulk


@settings(max_examples=400, deadline=None)
@given(lines=hs.lists(circle_lines(), min_size=1, max_size=4))
def test_generated_circle_lines_bulk_equals_grammar(lines):
    took = _check_arc_batch(lines)
    refs = [lark_record(x) for x in lines]
    canonical = all(isinstance(r, st.Circle) and not r.words and r.times is None
                    and len(r.values) in (6, 7, 11) and x.startswith("CIRCLE/")
                    for x, r in zip(lines, refs, strict=True))
    if canonical:
        assert took, lines


def test_mixed_words_are_not_one_batch():
    assert fastlane.arc_text("MOVARC/0,0,0,0,0,1,1,ANGLE,90\nCIRCLE/0,0,0,0,0,1,1", 2) is None


_START = "GOTO/1,0,0"
_EVENTS = hs.sampled_from(["CUTCOM/LEFT", "CUTCOM/OFF", "COOLNT/ON", "COOLNT/FOO", "coolnt/on",
                           "SEQNO/5", "PAINT/COLOR,3", "RAPID", "FEDRAT/MMPM,500", "$$ note",
                           "CUTCOM/LEFT,XYPLAN", "TOOLNO/1,TURN", "CLAMP/ON", "SPINDL/100,RPM"])
_GOTOS = hs.sampled_from(["GOTO/0,1,0", "GOTO/-1,0,0", "GOTO/0,-1,0.5", "GOTO/1,0,1",
                          "GOTO/0,1,0,0,0,1", "GOTO/0.7071068,0.7071068,0"])
_ARCS = hs.sampled_from(["MOVARC/0,0,0,0,0,1,1,ANGLE,90", "MOVARC/0,0,0,0,0,1,1., ANGLE, 180.",
                         "MOVARC/0,0,0,0,0,-1,1,ANGLE,90", "MOVARC/0,0,0,0,0,1,1,ANGLE,-5",
                         "MOVARC/0,0,0,0,0,0,1,ANGLE,90", "CIRCLE/0,0,0,0,0,1,1",
                         "CIRCLE/0,0,0,0,0,1", "CIRCLE/0,0,0,0,0,-1,1,0.06,0.5,2,0",
                         "CIRCLE/0,0,0,0,0,1,1,CLW", "CIRCLE/0,0,0,0,0,1,1,TIMES,1",
                         "CIRCLE/0,0,0,0,0,1,2", "CIRCLE / 0,0,0,0,0,1,1"])


@settings(max_examples=150, deadline=None)
@given(body=hs.lists(hs.one_of(_GOTOS, _GOTOS, _ARCS, _EVENTS), max_size=30),
       lenient=hs.booleans(), convention=hs.sampled_from([None, "nx", "rhr"]))
def test_generated_runs_with_arcs_and_events_fast_equals_grammar(body, lenient, convention):
    _compare_files("\n".join([_START, *body, "GOTO/0,1,0"]),
                   policy="lenient" if lenient else "default", arc_convention=convention)


def test_long_arc_runs_fast_equals_grammar():
    """Runs longer than the block size with an arc before every other GOTO (Autodesk)."""
    rng = np.random.default_rng(11)
    out = ["UNITS/MM", "FEDRAT/1000.,MMPM", "GOTO/10.,0.,0."]
    for k in range(20_000):
        a = rng.uniform(0, 2 * np.pi)
        z = -k * 0.001
        if k % 97 == 0:
            out.append("CUTCOM/LEFT" if k % 2 else "RAPID")
        out.append(f"MOVARC/0., 0., {z:.6f}, 0., 0., 1., 10., ANGLE, 30.")
        out.append(f"GOTO/{10 * np.cos(a):.6f}, {10 * np.sin(a):.6f}, {z:.6f}")
    result = _compare_files("\n".join(out))
    assert result[0] != "error"


def test_corpus_takes_the_bulk_paths(monkeypatch):
    """The corpus goes through the bulk arc conversion and the lark-free text statements
    (so that the corpus comparison in test_parse_fastlane checks them)."""
    files = corpus_files()
    if not files:
        pytest.skip("corpus ../shared/corpus/cl not present")
    taken = {"MOVARC/": 0, "CIRCLE/": 0}
    real = fastlane.arc_text

    def counting(joined, n):
        got = real(joined, n)
        if got is not None:
            taken[joined[:7]] += n
        return got

    monkeypatch.setattr(fastlane, "arc_text", counting)
    from postproc.diagnostics import Diagnostics
    from postproc.parse import parse_text

    for path in files:
        try:
            parse_text(_read_text(path), path.name, diag=Diagnostics(quiet=True),
                       policy="lenient", require_motion=False)
        except Exception:  # noqa: BLE001 - turning files are refused in every mode
            pass
    assert taken["MOVARC/"] > 10_000 and taken["CIRCLE/"] > 1_000, taken


# --- caches -----------------------------------------------------------------------------

def test_cache_hit_is_the_record_built_at_that_line():
    clear_caches()
    for text in ["FEDRAT/MMPM,500", "RAPID", "CUTCOM/LEFT", "PAINT/COLOR,3", "$$ x",
                 "COOLNT/ON", "MOVARC/0,0,0,0,0,1,1,ANGLE,90", "CIRCLE/1,2,3,0,0,1"]:
        first = fastlane.statement(text, 3)
        again = fastlane.statement(text, 17)
        fresh = fastlane._statement(text, 17)
        assert again == fresh and repr(again) == repr(fresh) and again.line == 17
        assert fastlane.statement(text, 3) == first and first.line == 3
    parser = StatementParser()
    for text in ["SPINDL/RPM,1000,CLW", "TOOL PATH/OP,TOOL,T1", "PPRINT/ a b ",
                 "LOADTL/2", "MSYS/0,0,0,1,0,0,0,1,0"]:
        a = parser.parse(text, 4)
        b = parser.parse(text, 9)
        assert repr(b) == repr(LARK.parse(text, 9)) and repr(a) == repr(LARK.parse(text, 4))


def test_cache_does_not_keep_errors():
    parser = StatementParser()
    for _ in range(2):
        with pytest.raises(StatementError):
            parser.parse("GOTO/1e999,0,0", 1)


def test_cache_is_bounded():
    cache = StatementCache(size=4)
    calls = []

    def build(text, line):
        calls.append(text)
        return st.Rapid(line)

    for k in range(10):
        cache.get(f"RAPID{k}", k, build)
    assert len(cache.table) <= 4 and len(calls) == 10
    assert cache.get("RAPID9", 30, build) == st.Rapid(30) and len(calls) == 10
