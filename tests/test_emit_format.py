"""The vectorized formatter: one rounding rule (half away from zero of the float64
product), no negative zero, signs, points, trailing zeros, modal suppression, block
numbers, and read-back of exactly what was written."""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from postproc.diagnostics import Diagnostics, UserError
from postproc.emit.numfmt import BlockMatrix, fixed_point, fixed_point_scalar, format_fixed

values = st.floats(min_value=-99999.0, max_value=99999.0, allow_nan=False)


def reference(value: float, decimals: int, *, sign=False, strip=False, point=False) -> str:
    """Independent reference: Decimal of the float64 product, ROUND_HALF_UP (= half away
    from zero), then plain string building."""
    scaled = Decimal(float(value) * 10.0**decimals).quantize(Decimal(1), rounding=ROUND_HALF_UP)
    n = int(scaled)
    text = str(abs(n)).rjust(decimals + 1, "0")
    whole, frac = text[: len(text) - decimals], text[len(text) - decimals :]
    if strip:
        frac = frac.rstrip("0")
    body = whole + ("." + frac if frac else ("." if point else ""))
    if n < 0:
        return "-" + body
    return ("+" if sign else "") + body


@settings(max_examples=300, deadline=None)
@given(st.lists(values, min_size=1, max_size=40), st.integers(0, 5), st.booleans(),
       st.booleans(), st.booleans())
def test_number_column_matches_reference(column, decimals, sign, strip, point):
    b = BlockMatrix(len(column))
    b.text("X")
    b.number(fixed_point(np.array(column), decimals), decimals, sign=sign,
             strip_zeros=strip, point=point)
    text, ends = b.render()
    lines = text.decode().splitlines()
    assert len(lines) == len(column) == ends.size
    for line, v in zip(lines, column, strict=True):
        assert line == "X" + reference(v, decimals, sign=sign, strip=strip, point=point)
        assert format_fixed(v, decimals, sign=sign, strip_zeros=strip, point=point) == line[1:]


@settings(max_examples=300, deadline=None)
@given(value=st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(-10**7, 10**7).map(lambda i: i / 2000.0),  # exact ties at 3 decimals
    st.sampled_from([0.0, -0.0, 1.8145, -1.8145, 0.0045, -0.0005, 1e12, -1e12, 5e-324])),
    decimals=st.integers(0, 6))
def test_one_number_is_fixed_as_a_column_is(value, decimals):
    """``fixed_point_scalar`` (the one-number path of events and transitions) gives the
    vectorized ``fixed_point`` exactly, and refuses what it refuses."""
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # 1e308 * 10**6 is inf: refused
            expected = int(fixed_point(np.array([value]), decimals)[0])
    except ValueError:
        with pytest.raises(ValueError):
            fixed_point_scalar(value, decimals)
        return
    assert fixed_point_scalar(value, decimals) == expected
    assert fixed_point_scalar(np.float64(value), decimals) == expected


def test_rounding_rule_and_negative_zero():
    # 0.0045 is 0.00449999... in binary: Python's '%.3f' rounds that down; the product
    # 0.0045 * 1000 is exactly 4.5 in float64, which rounds away from zero.
    assert format_fixed(0.0045, 3) == "0.005"
    assert f"{0.0045:.3f}" == "0.004"
    assert format_fixed(-2.5, 0) == "-3"
    assert format_fixed(2.5, 0) == "3"
    assert format_fixed(-0.0004, 3) == "0.000"
    assert format_fixed(-0.0, 3, sign=True) == "+0.000"
    assert format_fixed(0.49999999999999994, 0) == "0"  # no float "+0.5" trap
    fixed = fixed_point(np.array([-0.0004, -0.0, -1e-12]), 3)
    assert fixed.tolist() == [0, 0, 0]
    with pytest.raises(ValueError):
        fixed_point(np.array([np.nan]), 3)


def test_presence_masks_drop_words_and_lines():
    b = BlockMatrix(3)
    b.text("G1", np.array([True, False, False]))
    present = np.array([True, True, False])
    b.text(" X", present)
    b.number(np.array([1000, 2000, 3000]), 3, present=present)
    b.text(" Y")
    b.number(np.array([-5, 0, 5]), 1)
    text, _ = b.render(np.array([True, True, True]))
    assert text.decode() == "G1 X1.000 Y-0.5\n X2.000 Y0.0\n Y0.5\n"
    text, ends = b.render(np.array([True, False, True]))
    assert text.decode() == "G1 X1.000 Y-0.5\n Y0.5\n" and ends.tolist() == [16, 22]


def _stand_in_program(dialect: str, n: int = 40, seed: int = 0, **controller):
    """A program from hand-made joints on a stand-in XYZAC machine (no FK needed)."""
    from types import SimpleNamespace

    from postproc.emit import emit_program
    from postproc.kinematics.records import JointPath
    from postproc.machine.controller import ControllerProfile
    from postproc.parse.records import ToolChange, Toolpath

    rng = np.random.default_rng(seed)
    q = np.cumsum(rng.normal(0, 1, (n, 5)), axis=0)
    q[:, 3:] = np.radians(q[:, 3:] * 10)
    q[::3, 0] = q[np.maximum(np.arange(0, n, 3) - 1, 0), 0]  # some unchanged words
    kinds = np.ones(n, np.uint8)
    kinds[0] = 0
    # tool 1 loaded at the start (Fanuc refuses a program that loads no tool: no G43 H0)
    tp = Toolpath("stand-in.cls", q[:, :3].copy(), np.tile([0, 0, 1.0], (n, 1)),
                  np.where(kinds == 1, 700.0, np.nan), kinds, np.arange(1, n + 1, dtype=np.int32),
                  events=(ToolChange(0, 1, 1),))
    jp = JointPath(q, ("X", "Y", "Z", "A", "C"), (False, False, False, True, True),
                   np.zeros(n, bool), np.zeros(n, bool))
    machine = SimpleNamespace(controller=ControllerProfile(dialect=dialect, **controller),
                              axes=(), name="stand-in", letters=("X", "Y", "Z", "A", "C"),
                              rotary_mask=np.array([False, False, False, True, True]))
    return emit_program(machine, tp, jp, diag=Diagnostics(quiet=True)), machine, q


@pytest.mark.parametrize("dialect", ["linuxcnc", "fanuc", "sinumerik", "heidenhain"])
def test_read_back_gives_exactly_the_written_values(dialect):
    from postproc.emit import read_program

    program, machine, q = _stand_in_program(dialect, n=60)
    rb = read_program(program, machine)
    out = q.copy()
    out[:, 3:] = np.degrees(q[:, 3:])
    expected = np.column_stack([fixed_point(out[:, j], 3) for j in range(5)]) / 1000.0
    # every move changes some word: none dropped; around them the approach (rotary axes,
    # X Y, Z) and the end (retract, rotary axes home) of the transition planner
    assert len(rb) == len(q) + 5
    assert rb.rapid[:3].all() and rb.rapid[-2:].all()
    rb_values = rb.values[3:-2]
    assert np.array_equal(rb_values, expected)
    assert rb.rapid[3:-2].tolist() == [True] + [False] * (len(q) - 1)


@pytest.mark.parametrize("dialect", ["linuxcnc", "fanuc", "sinumerik", "heidenhain"])
def test_modal_suppression_never_repeats_an_unchanged_word(dialect):
    from postproc.emit import read_program

    program, machine, _ = _stand_in_program(dialect, n=60)
    previous: dict[str, str] = {}
    text = program.splitlines()
    # the CL moves after the first (which restates every word after the approach), without
    # the transition planner's blocks around them
    rows = read_program(program, machine).line[4:-2]
    for line in (text[r - 1] for r in rows):
        words = line.split()
        if not any(w[:1] in "XYZAC" and len(w) > 1 for w in words):
            continue
        for w in words[1:]:
            if w[:1] in "XYZAC":
                assert previous.get(w[0]) != w, f"{w} repeated in {line!r}"
                previous[w[0]] = w


def test_unsuppressed_output_restates_every_word():
    from postproc.emit import read_program

    program, machine, q = _stand_in_program("linuxcnc", n=10, modal=False)
    text = program.splitlines()
    moves = [text[r - 1] for r in read_program(program, machine).line[3:-2]]
    assert len(moves) == 10
    assert all(all(f" {c}" in line for c in "XYZAC") for line in moves)
    assert all(" F" in line for line in moves[1:])


def test_block_numbers_start_step_wrap():
    program, _, _ = _stand_in_program("fanuc", n=30, line_start=5, line_step=5, line_wrap=50)
    numbers = [int(line.split()[0][1:]) for line in program.splitlines() if line.startswith("N")]
    assert numbers[:10] == [5, 10, 15, 20, 25, 30, 35, 40, 45, 50]
    assert numbers[10:12] == [5, 10]
    program, _, _ = _stand_in_program("heidenhain", n=5)
    assert [int(line.split()[0]) for line in program.splitlines()] == list(range(len(
        program.splitlines())))
    program, _, _ = _stand_in_program("linuxcnc", n=5, line_numbers=False)
    assert not any(line.startswith("N") for line in program.splitlines())


def test_dialect_number_styles():
    fanuc, _, _ = _stand_in_program("fanuc", n=5)
    heid, _, _ = _stand_in_program("heidenhain", n=5)
    moves = [line for line in fanuc.splitlines() if " X" in line or " Y" in line]
    assert all("." in w for line in moves for w in line.split()[1:] if w[0] in "XYZACF")
    hmoves = [line for line in heid.splitlines() if " L " in f" {line} "]
    assert all(w[1] in "+-" for line in hmoves for w in line.split()[2:] if w[0] in "XYZAC")


def test_inverse_time_blocks_always_carry_f():
    program, _, _ = _stand_in_program("linuxcnc", n=40)
    mode = "G94"
    for line in program.splitlines():
        if " G93" in line:
            mode = "G93"
        if " G94" in line:
            mode = "G94"
        if mode == "G93" and " X" in line and " G0 " not in f"{line} ":  # rapids need none
            assert " F" in line, line


def test_overlong_line_is_a_located_error():
    with pytest.raises(UserError) as err:
        _stand_in_program("linuxcnc", n=5, max_line_length=40)
    assert "max_line_length" in err.value.message and err.value.where.line > 0


def test_tcp_without_a_controller_tcp_function_is_an_error():
    with pytest.raises(UserError) as err:
        _stand_in_program("linuxcnc", n=5, output_mode="tcp")
    assert "tcp_on" in err.value.message


def test_profile_tcp_blocks_override_the_dialect():
    from postproc.emit.setup import resolve_setup

    program, machine, _ = _stand_in_program("fanuc", n=3)
    machine.controller = machine.controller.model_copy(
        update={"output_mode": "tcp", "tcp_on": "M428", "tcp_off": "M429"})
    machine.controller = machine.controller.model_copy(update={"dialect": "linuxcnc"})
    setup = resolve_setup(machine, machine.letters, (False, False, False, True, True))
    assert setup.tcp and setup.tcp_on == ("M428",) and setup.tcp_off == ("M429",)
    assert not setup.inverse_time  # TCP feeds are tool-tip feeds


def test_empty_and_single_pose_programs():
    from postproc.emit import emit_program, read_program
    from postproc.kinematics.records import JointPath
    from postproc.machine import load_machine
    from postproc.parse.records import Toolpath

    machine = load_machine("xyzac-trt")
    for n in (0, 1):
        tp = Toolpath("e.cls", np.zeros((n, 3)), np.tile([0, 0, 1.0], (n, 1)), np.full(n, np.nan),
                      np.zeros(n, np.uint8), np.arange(n, dtype=np.int32))
        jp = JointPath(np.zeros((n, 5)), machine.letters, tuple(machine.rotary_mask),
                       np.zeros(n, bool), np.zeros(n, bool))
        program = emit_program(machine, tp, jp, diag=Diagnostics(quiet=True))
        assert program.startswith("%\n") and program.endswith("M2\n%\n")
        # one pose: the approach (rotary axes, X Y, Z), the pose, the retract, rotaries home
        assert len(read_program(program, machine)) == (n + 5 if n else 0)


def test_feed_move_without_a_feed_is_a_located_error():
    from postproc.emit import emit_program
    from postproc.kinematics.records import JointPath
    from postproc.machine import load_machine
    from postproc.parse.records import Toolpath

    machine = load_machine("xyzac-trt")
    tp = Toolpath("e.cls", np.zeros((2, 3)), np.tile([0, 0, 1.0], (2, 1)), np.full(2, np.nan),
                  np.ones(2, np.uint8), np.array([5, 6], dtype=np.int32))
    jp = JointPath(np.array([[0, 0, 0, 0, 0], [1, 0, 0, 0, 0.0]]), machine.letters,
                   tuple(machine.rotary_mask), np.zeros(2, bool), np.zeros(2, bool))
    with pytest.raises(UserError) as err:
        emit_program(machine, tp, jp, diag=Diagnostics(quiet=True))
    assert err.value.format().startswith("e.cls:5:1: error: feed move before any feed rate")


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["linuxcnc", "fanuc", "sinumerik", "heidenhain"]),
       st.integers(0, 2**31), st.integers(1, 5), st.integers(0, 5), st.booleans(),
       st.booleans(), st.booleans())
def test_read_back_property(dialect, seed, linear_decimals, rotary_decimals, strip, sign,
                            modal):
    """Whatever the formatting options, reading the program back gives exactly the
    rounded values that were written, block by block."""
    from postproc.emit import read_program

    program, machine, q = _stand_in_program(
        dialect, n=25, seed=seed, linear_decimals=linear_decimals,
        rotary_decimals=rotary_decimals, strip_zeros=strip, force_sign=sign, modal=modal)
    rb = read_program(program, machine)
    out = q.copy()
    out[:, 3:] = np.degrees(q[:, 3:])
    dec = [linear_decimals] * 3 + [rotary_decimals] * 2
    fixed = np.column_stack([fixed_point(out[:, j], dec[j]) for j in range(5)])
    keep = np.ones(len(q), bool)
    keep[1:] = np.any(fixed[1:] != fixed[:-1], axis=1)  # a block that changes no word is dropped
    expected = fixed[keep] / 10.0 ** np.array(dec)
    values = rb.values[3:-2]  # without the approach (3 blocks) and the end (2)
    assert values.shape == expected.shape
    assert np.allclose(values, expected, rtol=0, atol=1e-12)


def test_header_footer_templates_and_reproducible_output():
    header = ["%", "(PROGRAM {part} ON {machine})", "G21 G90 G94 G17 G40 G49 G80"]
    first, machine, _ = _stand_in_program("linuxcnc", n=8, header=header,
                                          footer=["M30", "(END {part})", "%"])
    lines = first.splitlines()
    assert lines[0] == "%" and lines[1] == "N10 (PROGRAM stand-in ON stand-in)"
    assert lines[-3:] == ["N230 M30", "N240 (END stand-in)", "%"]  # numbered, but not "%"
    again, _, _ = _stand_in_program("linuxcnc", n=8, header=header,
                                    footer=["M30", "(END {part})", "%"])
    assert first == again  # no date, no clock: the same input gives the same bytes


@pytest.mark.parametrize("text", ["MSG, stop here", "debug,x", "PROBEOPEN results.txt",
                                  "probeclose", "LOGOPEN /tmp/x", "logclose", "LOGAPPEND f"])
def test_linuxcnc_comments_from_the_cl_are_never_active(text):
    """A CL comment must not become one of LinuxCNC's active comments (a message, a print,
    or a log / probe file opened or closed on the control: rs274ngc's comment keywords)."""
    from postproc.emit.dialects import DIALECTS

    line = DIALECTS["linuxcnc"].comment(text)
    body = line[1:-1].lstrip().lower()
    for word in ("msg,", "debug,", "print,", "log,"):
        assert not body.replace(" ", "").startswith(word), line
    for word in ("probeopen", "probeclose", "logopen", "logclose", "logappend"):
        assert not body.startswith(word), line
