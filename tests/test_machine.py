"""Machine profiles: the bundled ones load, bad ones are errors naming file, line, field."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from typer.testing import CliRunner

from postproc.diagnostics import UserError
from postproc.machine import Machine, list_machines, load_machine, parse_machine
from postproc.machine.cli import app
from postproc.resources import machines_dir

BUNDLED = {
    "generic-3axis", "hermle-c42", "dmu-65-monoblock", "grob-g550", "xyzac-trt",
    "xyzbc-trt", "paper-sim",
}

GOOD = """\
name = "mine"
description = "test machine"
dof = 5

[controller]
dialect = "heidenhain"

[[axes]]
letter = "X"
kind = "linear"
chain = "tool"
direction = [1.0, 0.0, 0.0]

[[axes]]
letter = "Y"
kind = "linear"
chain = "tool"
direction = [0.0, 1.0, 0.0]

[[axes]]
letter = "Z"
kind = "linear"
chain = "tool"
direction = [0.0, 0.0, 1.0]

[[axes]]
letter = "A"
kind = "rotary"
chain = "workpiece"
direction = [1.0, 0.0, 0.0]
point = [0.0, 0.0, -80.0]
limits = [-110.0, 110.0]

[[axes]]
letter = "C"
kind = "rotary"
chain = "workpiece"
direction = [0.0, 0.0, 1.0]
"""


def test_bundled_profiles_all_load():
    assert set(list_machines()) == BUNDLED
    for name in BUNDLED:
        m = load_machine(name)
        assert m.name == name and m.description
        text = (machines_dir() / f"{name}.toml").read_text()
        assert text.startswith("# "), f"{name}: needs a comment on what it models"
        assert m.controller.dialect in {"heidenhain", "sinumerik", "fanuc", "linuxcnc"}


def test_profile_facts():
    assert load_machine("hermle-c42").controller.dialect == "heidenhain"
    assert load_machine("dmu-65-monoblock").controller.dialect == "sinumerik"
    assert load_machine("grob-g550").controller.dialect == "sinumerik"
    b = load_machine("dmu-65-monoblock").axis("B")
    assert abs(np.degrees(np.arccos(np.dot(b.direction, [0, 0, 1]))) - 45.0) < 1e-9
    grob = load_machine("grob-g550")
    assert grob.tool.axis == (0.0, 0.0, 1.0) and grob.axis("B").direction == (0.0, 1.0, 0.0)
    assert grob.axis("A").chain == "tool" and grob.axis("B").chain == "workpiece"
    for name in ("xyzac-trt", "xyzbc-trt"):
        m = load_machine(name)
        assert m.controller.dialect == "linuxcnc"
        assert all(a.decimals == 4 for a in m.axes)
        assert m.controller.linear_decimals == 4 and m.controller.rotary_decimals == 4
        assert m.axis("C").limits is None
        assert m.axes[3].limits == (-100.0, 100.0)
        assert all(m.axis(c).limits == (-1000.0, 1000.0) for c in "XYZ")


def test_machine_helpers():
    m = load_machine("hermle-c42")
    assert m.letters == ("X", "Y", "Z", "A", "C")
    assert m.rotary_mask.tolist() == [False, False, False, True, True]
    assert m.chain("workpiece") == ("A", "C") and m.chain("tool") == ("X", "Y", "Z")
    assert m.product_order == (4, 3, 0, 1, 2)  # C, A, then X, Y, Z (eqn 4)
    assert m.twists.shape == (5, 6)
    assert np.allclose(m.twists[3], [0, -100.0, 0, 1, 0, 0])  # v = q x w
    assert m.motion.linearize_tol_mm == 0.005 and m.singular_cone_deg == 5e-6
    with pytest.raises(KeyError):
        m.axis("B")


def test_profile_is_frozen():
    m = load_machine("hermle-c42")
    with pytest.raises(ValidationError):
        m.name = "other"  # type: ignore[misc]


def test_good_user_profile_and_path_loading(tmp_path: Path):
    path = tmp_path / "mine.toml"
    path.write_text(GOOD)
    m = load_machine(str(path))
    assert isinstance(m, Machine) and m.dof == 5 and m.letters == ("X", "Y", "Z", "A", "C")


def _error(text: str, tmp_path: Path) -> UserError:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError) as err:
        load_machine(str(path))
    assert err.value.where is not None and err.value.where.file == str(path)
    return err.value


def _line_of(text: str, pattern: str, nth: int = 0) -> int:
    hits = [i + 1 for i, line in enumerate(text.splitlines()) if re.search(pattern, line)]
    return hits[nth]


@pytest.mark.parametrize(
    "old,new,field,words,line_pattern,nth",
    [
        ("direction = [0.0, 1.0, 0.0]", "direction = [0.0, 0.0, 0.0]", "axes[1].direction",
         "zero vector", r"direction = \[0.0, 0.0, 0.0\]", 0),
        ("direction = [0.0, 1.0, 0.0]", "direction = [0.0, 0.7, 0.7]", "axes[1].direction",
         "not a unit vector", r"0\.7, 0\.7", 0),
        ("limits = [-110.0, 110.0]", "limits = [110.0, -110.0]", "axes[3].limits",
         "reversed", r"^limits", 0),
        ('letter = "C"', 'letter = "A"', "axes[4].letter", "two axes with the letter",
         r'letter = "A"', 1),
    ],
)
def test_bad_profile_names_file_line_field(tmp_path, old, new, field, words, line_pattern, nth):
    text = GOOD.replace(old, new, 1)
    err = _error(text, tmp_path)
    assert err.message.startswith(f"{field}: "), err.message
    assert words in err.message
    assert err.where.line == _line_of(text, line_pattern, nth)
    where = err.where
    assert err.format().startswith(f"{where.file}:{where.line}:{where.col}: error: {field}: ")


def test_parallel_rotary_axes_cannot_reach_5_dof(tmp_path):
    text = GOOD.replace("direction = [1.0, 0.0, 0.0]\npoint", "direction = [0.0, 0.0, 1.0]\npoint")
    err = _error(text, tmp_path)
    assert err.message.startswith("axes[3].direction: ") or err.message.startswith(
        "axes[4].direction: ")
    assert "parallel" in err.message and "4 DOF" in err.message


def test_claimed_dof_is_checked(tmp_path):
    text = GOOD.replace("dof = 5", "dof = 4")
    err = _error(text, tmp_path)
    assert err.message.startswith("dof: ")
    assert "claims 4" in err.message and "reach 5" in err.message
    assert err.where.line == 3


def test_unknown_field_is_named(tmp_path):
    text = GOOD.replace('chain = "workpiece"\ndirection = [0.0, 0.0, 1.0]',
                        'chain = "workpiece"\ndirection = [0.0, 0.0, 1.0]\nspeed = 3')
    err = _error(text, tmp_path)
    assert err.message.startswith("axes[4].speed: unknown field"), err.message
    assert err.where.line == _line_of(text, r"^speed")


def test_unknown_top_level_table_and_missing_field(tmp_path):
    err = _error(GOOD + "\n[spindle]\nmax_rpm = 10000\n", tmp_path)
    assert err.message.startswith("spindle: unknown field")
    err = _error(GOOD.replace('name = "mine"\n', ""), tmp_path)
    assert err.message.startswith("name: required field missing")


def test_wrong_types_and_values(tmp_path):
    err = _error(GOOD.replace('kind = "rotary"', 'kind = "rotational"', 1), tmp_path)
    assert err.message.startswith("axes[3].kind: ")
    err = _error(GOOD.replace("limits = [-110.0, 110.0]", 'limits = ["-110", 110.0]'), tmp_path)
    assert err.message.startswith("axes[3].limits")
    err = _error(GOOD.replace('dialect = "heidenhain"', 'dialect = "mazak"'), tmp_path)
    assert err.message.startswith("controller.dialect: ")


def test_linear_axes_must_span_space(tmp_path):
    text = GOOD.replace("direction = [0.0, 0.0, 1.0]", "direction = [0.6, 0.8, 0.0]", 1)
    err = _error(text, tmp_path)
    assert "not independent" in err.message


def test_toml_syntax_error_has_line(tmp_path):
    err = _error(GOOD.replace("dof = 5", "dof = = 5"), tmp_path)
    assert err.where.line == 3 and "invalid TOML" in err.message


def test_a_toml_error_at_the_end_of_the_file_is_located_there():
    """tomllib says "at end of document" (no line, no column) for a quote never closed;
    the error still names a line and column: the file's last."""
    from postproc.machine.loader import parse_machine

    text = "'# a comment turned into a quoted key\n[controller]\ndialect = \"fanuc\"\n"
    with pytest.raises(UserError) as err:
        parse_machine(text, "m.toml")
    where = err.value.where
    assert (where.line, where.col) == (3, 18) and "invalid TOML" in err.value.message
    assert "at the end of the file" in err.value.message


def test_unknown_name_is_a_user_error():
    with pytest.raises(UserError) as err:
        load_machine("no-such-machine")
    assert "hermle-c42" in err.value.message


def test_parse_machine_from_text():
    m = parse_machine(GOOD, "inline.toml")
    assert m.name == "mine"


runner = CliRunner()


def test_cli_lists_bundled_profiles():
    res = runner.invoke(app, [])
    assert res.exit_code == 0
    names = [line.split()[0] for line in res.output.splitlines()]
    assert set(names) == BUNDLED
    assert "Heidenhain" in res.output
    assert runner.invoke(app, ["list"]).output == res.output


def test_cli_show_prints_the_toml():
    res = runner.invoke(app, ["show", "hermle-c42"])
    assert res.exit_code == 0
    assert res.output == (machines_dir() / "hermle-c42.toml").read_text()


def test_cli_check_good_and_bad(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text(GOOD)
    res = runner.invoke(app, ["check", str(good)])
    assert res.exit_code == 0 and f"{good}: ok: mine" in res.output and "5 DOF" in res.output
    bad = tmp_path / "bad.toml"
    text = GOOD.replace("limits = [-110.0, 110.0]", "limits = [110.0, -110.0]")
    bad.write_text(text)
    res = runner.invoke(app, ["check", str(bad)])
    assert res.exit_code == 2
    line = _line_of(text, r"^limits")
    assert res.output.startswith(f"{bad}:{line}:10: error: axes[3].limits: reversed")
    assert "Traceback" not in res.output
    res = runner.invoke(app, ["check", str(tmp_path / "absent.toml")])
    assert res.exit_code == 2 and "not found" in res.output


def test_profile_frames_are_cached_by_their_bits():
    """A -0.0 and a 0.0 component give differently signed zeros in the frame: the cache
    must not hand one the other's (the same input must give the same bits in any order)."""
    from postproc.machine.model import _frame

    plain = _frame(np.array([0.0, 0.0, 1.0]), None)
    signed = _frame(np.array([-0.0, 0.0, 1.0]), None)
    assert plain.tobytes() != signed.tobytes()
    _frame.__globals__["_frame_of"].cache_clear()
    assert _frame(np.array([-0.0, 0.0, 1.0]), None).tobytes() == signed.tobytes()
    assert _frame(np.array([0.0, 0.0, 1.0]), None).tobytes() == plain.tobytes()
