"""Load machine profiles: a bundled name (``machines/<name>.toml``) or a path."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from pydantic import ValidationError

from postproc.diagnostics import Location, UserError
from postproc.machine.model import Machine
from postproc.resources import machines_dir


def list_machines() -> list[str]:
    """Names of the bundled profiles, sorted."""
    return sorted(p.stem for p in machines_dir().glob("*.toml"))


def machine_path(name_or_path: str | Path) -> Path:
    """The profile file for a bundled name or a path."""
    text = str(name_or_path)
    candidate = Path(text)
    if candidate.suffix == ".toml" or candidate.exists() or "/" in text or "\\" in text:
        if not candidate.is_file():
            raise UserError(f"machine profile {text!r} not found", Location(text))
        return candidate
    bundled = machines_dir() / f"{text}.toml"
    if bundled.is_file():
        return bundled
    raise UserError(
        f"unknown machine {text!r}; bundled profiles: {', '.join(list_machines())}"
        " (or give the path of a .toml file)"
    )


def load_machine(name_or_path: str | Path) -> Machine:
    """Load and validate a profile. A bad profile raises ``UserError`` naming the file,
    the field (dotted path, e.g. ``axes[3].direction``) and what is wrong."""
    if isinstance(name_or_path, Machine):
        return name_or_path
    path = machine_path(name_or_path)
    return parse_machine(decode_text(path.read_bytes(), str(path), "machine profile"),
                         str(path))


def decode_text(data: bytes, source: str, what: str) -> str:
    """``data`` as UTF-8 text (a UTF-8 byte-order mark is allowed); anything else is a
    ``UserError`` at the first byte that is not UTF-8."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise UserError(f"this {what} is UTF-16 text; save it as UTF-8",
                        Location(source, 1, 1))
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        start = err.start
        line = data.count(b"\n", 0, start) + 1
        col = start - (data.rfind(b"\n", 0, start) + 1) + 1
        raise UserError(
            f"this {what} is not UTF-8 text (byte 0x{data[start]:02x}, e.g. Latin-1 or a "
            "Windows code page); save it as UTF-8", Location(source, line, col)) from None


def toml_error(text: str, err: Exception) -> tuple[str, int, int]:
    """tomllib's error on ``text``: (message without its position, line, column). An
    error "at end of document" (a quote never closed) is placed at the file's end."""
    message = str(err)
    found = re.search(r"\(at line (\d+), column (\d+)\)", message)
    line, col = (int(found.group(1)), int(found.group(2))) if found else (0, 0)
    message = re.sub(r"\s*\(at line \d+, column \d+\)", "", message)
    if not found and "(at end of document)" in message:
        lines = text.rstrip("\n").split("\n")
        line, col = len(lines), len(lines[-1]) + 1
        message = message.replace("(at end of document)", "at the end of the file")
    return message, line, col


def parse_machine(text: str, source: str) -> Machine:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        message, line, col = toml_error(text, err)
        raise UserError(f"invalid TOML: {message}", _where(text, source, line, col)) from None
    try:
        return Machine.model_validate(data)
    except ValidationError as err:
        raise _user_error(err, data, text, source) from None


def _dotted(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _user_error(err: ValidationError, data: dict, text: str, source: str) -> UserError:
    first = err.errors()[0]
    loc = tuple(p for p in first["loc"] if p not in ("function-after", "function-before"))
    message = str(first["msg"])
    for prefix in ("Value error, ", "Assertion failed, "):
        if message.startswith(prefix):
            message = message[len(prefix):]
    # validators say "<field>: <problem>", the field relative to the model raising it
    found = re.match(r"^([A-Za-z_][\w.\[\]]*): (.*)$", message, re.S)
    base = _dotted(loc)
    if found and first["type"] == "value_error":
        sub, message = found.group(1), found.group(2)
        field = f"{base}.{sub}" if base else sub
    else:
        field = base or "(profile)"
    if first["type"] == "extra_forbidden":
        message = "unknown field"
    elif first["type"] == "missing":
        message = "required field missing"
    letter = _axis_letter(field, data)
    if letter:
        message += f" (axis {letter})"
    if len(err.errors()) > 1:
        message += f" [and {len(err.errors()) - 1} more problem(s)]"
    line = _field_line(text, field) or 1  # a missing top-level field: the file's start
    return UserError(f"{field}: {message}", _where(text, source, line, _value_col(text, line)))


def _value_col(text: str, line: int) -> int:
    """1-based column of the value on a ``key = value`` line (else its first character)."""
    lines = text.splitlines()
    if not 0 < line <= len(lines):
        return 1
    row = lines[line - 1]
    found = re.match(r"^(\s*[A-Za-z_][\w.-]*\s*=\s*)\S", row)
    if found:
        return len(found.group(1)) + 1
    return len(row) - len(row.lstrip()) + 1


def _axis_letter(field: str, data: dict) -> str | None:
    found = re.match(r"^axes\[(\d+)\]", field)
    if not found:
        return None
    try:
        letter = data["axes"][int(found.group(1))].get("letter")
    except (KeyError, IndexError, TypeError, AttributeError):
        return None
    return letter if isinstance(letter, str) else None


def _where(text: str, source: str, line: int, col: int) -> Location:
    lines = text.splitlines()
    shown = lines[line - 1].rstrip() if 0 < line <= len(lines) else None
    return Location(source, line, col, shown)


def _field_line(text: str, field: str) -> int:
    """Best-effort 1-based line of a dotted field in the TOML text (0 if not found)."""
    lines = text.splitlines()
    parts = re.findall(r"([A-Za-z_]\w*)(?:\[(\d+)\])?", field)
    start, end = 0, len(lines)
    table: list[str] = []
    for depth, (key, index) in enumerate(parts):
        last = depth == len(parts) - 1
        if index:
            # array of tables [[key]]: find its index-th header within the range
            headers = [
                n for n in range(start, end)
                if re.match(rf"^\s*\[\[\s*{'.'.join([*table, key])}\s*\]\]", lines[n])
            ]
            n = int(index)
            if n >= len(headers):
                return 0
            start = headers[n]
            end = headers[n + 1] if n + 1 < len(headers) else _next_table(lines, start, end)
            table = [*table, key]
            if last:
                return start + 1
            continue
        header = [
            n for n in range(start, end)
            if re.match(rf"^\s*\[\s*{'.'.join([*table, key])}\s*\]", lines[n])
        ]
        if header and not last:
            start = header[0]
            end = _next_table(lines, start, len(lines))
            table = [*table, key]
            continue
        for n in range(start, end):
            if re.match(rf"^\s*{key}\s*=", lines[n]):
                return n + 1
        if header:
            return header[0] + 1
        return start + 1 if depth else 0
    return 0


def _next_table(lines: list[str], start: int, end: int) -> int:
    for n in range(start + 1, end):
        if re.match(r"^\s*\[", lines[n]):
            return n
    return end
