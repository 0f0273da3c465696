"""Result files of the probing program: read them (``read_results``) and, for the
simulated measurement, write them as each control does (``format_results``).

Formats (docs/calibration.md):

* ``linuxcnc``: the ``PROBEOPEN`` log, one line per successful ``G38.2``: the nine
  coordinates X Y Z A B C U V W of the trigger point, white-space separated (mm, deg).
* ``tagged`` (Fanuc ``DPRNT``, Sinumerik ``WRITE``, Heidenhain ``FN 16``): one line per
  touch, ``T<n>`` and address/value pairs for every axis of the machine (``X  12.3456``,
  ``X12.3456``, ``X +12.3456``: spaces and a ``+`` are allowed).
* ``csv``: a header row naming the machine's axis letters (and optionally ``position``,
  ``touch``), then one row per touch; mm and degrees; ``#`` comments.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from postproc.calibrate.geometry import rotary_index
from postproc.calibrate.identify import Touches, group_positions
from postproc.diagnostics import Location, UserError

FORMATS = ("auto", "linuxcnc", "tagged", "csv")
LINUXCNC_AXES = "XYZABCUVW"
_NUM = r"[+-]?\s*(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
_PAIR = re.compile(rf"\b([A-Z])\s*({_NUM})")


def _value(tok: str) -> float:
    return float(tok.replace(" ", ""))


def detect_format(text: str) -> str:
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if re.match(r"^T\s*\d", line):
            return "tagged"
        fields = line.split()
        if all(re.fullmatch(_NUM, f) for f in fields):
            return "linuxcnc"
        return "csv"
    return "csv"


def read_results(path: str | Path, machine, fmt: str = "auto") -> Touches:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError("result file not found", Location(str(path))) from None
    except UnicodeDecodeError as err:
        raise UserError(f"not a text file ({err.reason})", Location(str(path))) from None
    return parse_results(text, str(path), machine, fmt)


def parse_results(text: str, source: str, machine, fmt: str = "auto") -> Touches:
    """Touches of a result file's text (module docstring); rotary positions are grouped
    from the recorded rotary values (or the ``position`` column of a CSV)."""
    if fmt not in FORMATS:
        raise UserError(f"unknown result format {fmt!r} (use {', '.join(FORMATS)})")
    if fmt == "auto":
        fmt = detect_format(text)
    letters = list(machine.letters)
    rot = np.asarray(machine.rotary_mask, dtype=bool)
    rows, lines, groups = [], [], []

    def fail(msg: str, lineno: int, col: int, raw: str) -> UserError:
        return UserError(msg, Location(source, lineno, col, raw))

    header = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip() if fmt == "csv" else raw.strip()
        if not line:
            continue
        if fmt == "linuxcnc":
            fields = line.split()
            if len(fields) != 9:
                raise fail(f"a PROBEOPEN log line has 9 numbers (X Y Z A B C U V W), not"
                           f" {len(fields)}", lineno, 1, raw)
            try:
                vals = dict(zip(LINUXCNC_AXES, (float(f) for f in fields), strict=True))
            except ValueError:
                raise fail("not a number in a PROBEOPEN log line", lineno, 1, raw) from None
            missing = [c for c in letters if c not in vals]
            if missing:
                raise fail(f"axis {missing[0]} is not in a LinuxCNC probe log", lineno, 1, raw)
            rows.append([vals[c] for c in letters])
        elif fmt == "tagged":
            pairs = {m.group(1): (m.group(2), m.start() + 1) for m in _PAIR.finditer(line)}
            if "T" not in pairs:
                raise fail("a result line starts with T<touch number>", lineno, 1, raw)
            row = []
            for c in letters:
                if c not in pairs:
                    raise fail(f"no value of axis {c} on this result line", lineno,
                               len(raw.rstrip()) + 1, raw)
                row.append(_value(pairs[c][0]))
            rows.append(row)
        else:
            fields = ([f.strip() for f in re.split(r"[,;]", line)]
                      if ("," in line or ";" in line) else line.split())
            if header is None:
                header = [f.upper() for f in fields]
                missing = [c for c in letters if c not in header]
                if missing:
                    raise fail(f"the header names no column {missing[0]} (the machine's"
                               f" axes are {''.join(letters)})", lineno, 1, raw)
                continue
            if len(fields) != len(header):
                raise fail(f"wrong number of columns: {len(fields)}, the header has"
                           f" {len(header)}", lineno, 1, raw)
            try:
                nums = [float(f) for f in fields]
            except ValueError:
                bad = next(f for f in fields if not _is_float(f))
                raise fail(f"{bad!r} is not a number", lineno, raw.find(bad) + 1,
                           raw) from None
            rows.append([nums[header.index(c)] for c in letters])
            if "POSITION" in header:
                groups.append(int(nums[header.index("POSITION")]))
        lines.append(lineno)
    if not rows:
        raise UserError("the result file has no touches", Location(source))
    values = np.array(rows, dtype=float)
    if not np.all(np.isfinite(values)):
        raise UserError("a result value is not finite", Location(source))
    joints = np.where(rot, np.radians(values), values)
    if groups:
        _, position = np.unique(np.array(groups), return_inverse=True)
    else:
        position = group_positions(joints, rotary_index(machine))
    return Touches(joints, position.astype(int), np.array(lines), source)


def _is_float(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


def format_results(dialect: str, machine, joints: np.ndarray, rotary_words: list[str]
                   ) -> str:
    """The result file the control of ``dialect`` writes for touches at ``joints`` (N, k)
    (mm, rad; the trigger positions); ``rotary_words`` (N,) the literal rotary text the
    program prints on each Sinumerik / Heidenhain line."""
    letters = list(machine.letters)
    rot = np.asarray(machine.rotary_mask, dtype=bool)
    vals = np.where(rot, np.degrees(joints), joints)
    out = []
    lin = [j for j in range(len(letters)) if not rot[j]]
    for i, row in enumerate(vals):
        t = i + 1
        if dialect == "linuxcnc":
            d = {c: 0.0 for c in LINUXCNC_AXES}
            d.update(zip(letters, row, strict=True))
            out.append(" ".join(f"{d[c]:.6f}" for c in LINUXCNC_AXES))
        elif dialect == "fanuc":  # DPRNT [30] and [44]: leading blanks, sign when < 0
            parts = [f"T{t:4d}"] + [f"{c}{v:10.4f}" for c, v in zip(letters, row, strict=True)]
            out.append(" ".join(parts))
        elif dialect == "sinumerik":  # REAL << string: plain decimal notation
            parts = [f"T{t}"] + [f"{letters[j]}{_plain(row[j])}" for j in lin]
            out.append(" ".join(parts) + " " + rotary_words[i])
        elif dialect == "heidenhain":  # the F-PRINT format file: %10.4LF
            parts = [f"T{t}", rotary_words[i]] + [f"{letters[j]}{row[j]:10.4f}" for j in lin]
            out.append(" ".join(parts))
        else:
            raise ValueError(dialect)
    return "\n".join(out) + "\n"


def _plain(value: float) -> str:
    text = f"{value:.6f}".rstrip("0").rstrip(".")
    return text if text not in ("-0", "") else "0"


def format_csv(machine, joints: np.ndarray, position: np.ndarray) -> str:
    """The documented plain CSV of touches (mm, degrees)."""
    letters = list(machine.letters)
    rot = np.asarray(machine.rotary_mask, dtype=bool)
    vals = np.where(rot, np.degrees(joints), joints)
    lines = ["# postproc touches: joint values at the trigger, mm and degrees",
             ", ".join(["position", "touch", *letters])]
    for i, row in enumerate(vals):
        lines.append(", ".join([str(int(position[i]) + 1), str(i + 1),
                                *(f"{v:.6f}" for v in row)]))
    return "\n".join(lines) + "\n"


__all__ = ["FORMATS", "detect_format", "format_csv", "format_results", "parse_results",
           "read_results"]
