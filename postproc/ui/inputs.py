"""Validation of the dialog's inputs: each returns a value or field errors, never raises
for bad input (the server keeps serving; the page shows the message at its step)."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from postproc.diagnostics import Diagnostics, UserError

CL_SUFFIXES = (".cls", ".cl", ".apt", ".aptsource", ".clf", ".ncl")


@dataclass(frozen=True)
class FieldError:
    """A problem with one field of an input: ``field`` (dotted path, e.g.
    ``axes[3].limits``, or the form field), ``line`` (0: unknown) and ``message``."""

    field: str
    message: str
    line: int = 0


def machine_profile_errors(text: str, source: str) -> list[FieldError]:
    """Every problem of a TOML machine profile, each against its field (empty: valid)."""
    from pydantic import ValidationError

    from postproc.machine.loader import _dotted, _field_line, parse_machine, toml_error
    from postproc.machine.model import Machine

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        message, line, _ = toml_error(text, err)
        return [FieldError("(TOML syntax)", f"invalid TOML: {message}", line)]
    try:
        Machine.model_validate(data)
    except ValidationError as err:
        out = []
        for e in err.errors():
            loc = tuple(p for p in e["loc"] if p not in ("function-after", "function-before"))
            field = _dotted(loc) or "(profile)"
            message = str(e["msg"]).removeprefix("Value error, ")
            if e["type"] == "extra_forbidden":
                message = "unknown field"
            elif e["type"] == "missing":
                message = "required field missing"
            out.append(FieldError(field, message, _line_of(text, field, _field_line)))
        return out
    try:  # checks beyond the model (the loader's own)
        parse_machine(text, source)
    except UserError as err:
        return [FieldError("(profile)", err.message, err.where.line if err.where else 0)]
    return []


def _line_of(text: str, field: str, field_line) -> int:
    """Line of ``field`` in the TOML text, or of its nearest enclosing field (an element
    of an inline array, ``axes[3].limits[1]``, is on the line of ``axes[3].limits``)."""
    while field:
        line = field_line(text, field)
        if line:
            return line
        cut = max(field.rfind("["), field.rfind("."))
        field = field[:cut] if cut > 0 else ""
    return 0


def map_errors(path: Path, machine) -> tuple[object | None, list[FieldError], list[str]]:
    """Load the error map at ``path`` for ``machine``: (ErrorMap or None, errors,
    warnings). A map whose ``# machine:`` line names another profile is refused when its
    error names do not fit this machine (the loader's error) and warned about otherwise."""
    from postproc.compensate.mapfile import load_error_map

    try:
        emap = load_error_map(path, machine)
    except UserError as err:
        line = err.where.line if err.where else 0
        return None, [FieldError("error map", err.message, line)], []
    warnings = []
    stated = emap.meta.get("machine", "").split()
    if stated and stated[0] != machine.name:
        warnings.append(f"this map was made for machine {stated[0]!r}, not {machine.name!r}"
                        " (its error names fit this machine, so it can be used as it is)")
    return emap, [], warnings


def map_summary(emap, machine, samples: int = 20_000) -> list[str]:
    """A few lines about a map: errors given, tables, worst volumetric error."""
    from postproc.compensate.cli import volumetric_errors

    required = [n for n in emap.names if not n.optional]
    lines = [f"{len(set(emap.given()))} of {len(required)} errors given (missing ones are 0);"
             f" interpolation {emap.method}"]
    for t in emap.tables:
        unit, scale = ("deg", 180.0 / math.pi) if t.rotary else ("mm", 1.0)
        lines.append(f"{t.axis} table: {t.positions.size} points over [{t.lo * scale:g},"
                     f" {t.hi * scale:g}] {unit}")
    tip, orient, q = volumetric_errors(machine, emap, samples=samples)
    lines.append(f"worst volumetric tool-tip error over {q.shape[0]:,} configurations:"
                 f" {tip.max():.2f} um (RMS {math.sqrt(np.mean(tip**2)):.2f} um); worst"
                 f" tool-axis error {orient.max():.2f} urad")
    return lines


def cl_errors(path: Path) -> tuple[int, list[FieldError]]:
    """Parse a CL file: (poses, errors) -- the first error located at its line."""
    from postproc.parse import read_toolpath

    try:
        tp = read_toolpath(path, diag=Diagnostics(quiet=True))
    except UserError as err:
        line = err.where.line if err.where else 0
        return 0, [FieldError("CL file", err.format(), line)]
    if len(tp) == 0:
        return 0, [FieldError("CL file", f"{path.name}: no motion (no GOTO) in this file")]
    return len(tp), []


def inside(folder: Path, candidate: str) -> Path | None:
    """``candidate`` (relative to ``folder``) resolved, if it is a file inside
    ``folder``; None for anything outside it (``..``, absolute paths, symlinks out)."""
    root = folder.resolve()
    try:
        target = (root / candidate).resolve()
    except (OSError, RuntimeError, ValueError):
        return None
    if not target.is_relative_to(root) or not target.is_file():
        return None
    return target


def cl_files(folder: Path, limit: int = 200) -> list[str]:
    """CL files in ``folder`` and its subfolders up to two levels (relative paths,
    sorted), hidden folders skipped."""
    root = folder.resolve()
    out = []
    for pattern in ("*", "*/*", "*/*/*"):
        for p in root.glob(pattern):
            rel = p.relative_to(root)
            if any(part.startswith(".") for part in rel.parts):
                continue
            if p.suffix.lower() in CL_SUFFIXES and p.is_file():
                out.append(rel.as_posix())
    return sorted(out)[:limit]


def int_field(form, name: str, default: int, lo: int, hi: int) -> tuple[int, FieldError | None]:
    raw = str(form.get(name, "") or "").strip()
    if not raw:
        return default, None
    try:
        value = int(raw)
    except ValueError:
        return default, FieldError(name, f"{name} must be a whole number, not {raw!r}")
    if not lo <= value <= hi:
        return default, FieldError(name, f"{name} must be {lo}..{hi}, not {value}")
    return value, None


def float_field(form, name: str) -> tuple[float | None, FieldError | None]:
    """An optional number field: None when empty (the bounds are ``run``'s, checked by
    ``cli_options.run_options``)."""
    raw = str(form.get(name, "") or "").strip()
    if not raw:
        return None, None
    try:
        value = float(raw)
    except ValueError:
        return None, FieldError(name, f"{name} must be a number, not {raw!r}")
    if not math.isfinite(value):
        return None, FieldError(name, f"{name} must be a finite number, not {raw!r}")
    return value, None


def tool_table_errors(path: Path) -> tuple[list[str], list[FieldError]]:
    """Read a tool table CSV as ``postproc run --tools`` does: (summary lines, errors --
    the first located at its line)."""
    from postproc.emit.tooltable import read_tool_table

    try:
        table = read_tool_table(path)
    except UserError as err:
        return [], [FieldError("tool table", err.message, err.where.line if err.where else 0)]
    if not table:
        return [], [FieldError("tool table", "no tools in this table (rows tool,length)")]
    shown = ", ".join(f"T{t} {v:g} mm" for t, v in sorted(table.items())[:12])
    more = f" and {len(table) - 12} more" if len(table) > 12 else ""
    return [f"{len(table)} tool(s): {shown}{more}"], []
