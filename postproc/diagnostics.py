"""User-facing errors and warnings, located as ``file:line:col``.

Every stage reports problems with the input through these types; ``cli.py`` prints them
to stderr and exits non-zero, without a traceback. Programming errors stay ordinary
exceptions.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import TextIO


@dataclass(frozen=True)
class Location:
    """A place in an input file. ``line`` and ``col`` are 1-based; 0 means unknown (a
    known line with an unknown column prints as column 1, the start of the statement)."""

    file: str
    line: int = 0
    col: int = 0
    text: str | None = None  # the offending source line, shown under the message

    def prefix(self) -> str:
        parts = [self.file]
        if self.line:  # file:line:col always; col 1 when a whole statement is meant
            parts.append(str(self.line))
            parts.append(str(self.col or 1))
        return ":".join(parts)


class UserError(Exception):
    """Bad input (CL file, profile, error map, options). Exit code ``exit_code``."""

    exit_code = 2

    def __init__(self, message: str, where: Location | None = None):
        super().__init__(message)
        self.message = message
        self.where = where

    def format(self) -> str:
        head = f"{self.where.prefix()}: " if self.where else ""
        out = f"{head}error: {self.message}"
        if self.where and self.where.text is not None:
            out += f"\n    {self.where.text}"
            if self.where.col:
                out += "\n    " + " " * (self.where.col - 1) + "^"
        return out


@dataclass
class Diagnostics:
    """Collects warnings and notes from every stage; ``cli`` prints them to stderr.

    ``warn_once`` keys a warning so that a repeated problem (one unknown major word on
    5,000 lines) is reported once with a count.
    """

    stream: TextIO | None = None
    quiet: bool = False
    messages: list[str] = field(default_factory=list)
    _once: dict[str, int] = field(default_factory=dict)
    _live: Diagnostics | None = field(default=None, repr=False)  # a buffer's: told now

    def _emit(self, kind: str, message: str, where: Location | None) -> None:
        head = f"{where.prefix()}: " if where else ""
        text = f"{head}{kind}: {message}"
        self.messages.append(text)
        if not self.quiet:
            print(text, file=self.stream or sys.stderr)

    def warn(self, message: str, where: Location | None = None) -> None:
        self._emit("warning", message, where)

    def note(self, message: str, where: Location | None = None) -> None:
        self._emit("note", message, where)

    def forward(self, text: str) -> None:
        """A message another ``Diagnostics`` made (its whole text), told here."""
        self.messages.append(text)
        if not self.quiet:
            print(text, file=self.stream or sys.stderr)

    def forward_untold(self, messages: list[str], since: int = 0) -> None:
        """Tell ``messages`` (another run's of the same input, in order) but for as many
        of each as this one told from its ``since``-th message on: what a run that went
        whole after part of it was told adds, none twice."""
        from collections import Counter

        told = Counter(self.messages[since:])
        for text in messages:
            if told[text]:
                told[text] -= 1
            else:
                self.forward(text)

    def buffer(self) -> Diagnostics:
        """A quiet Diagnostics for an attempt whose messages are told only if it succeeds
        (:meth:`take`); its ``warn_once`` keys start as a copy of this one's, and what it
        is told with :meth:`note_now` goes to this one at once."""
        return Diagnostics(quiet=True, _once=dict(self._once), _live=self)

    def note_now(self, message: str, where: Location | None = None) -> None:
        """A note the user must see when it is made, also from a :meth:`buffer` (that
        something is about to take long: the kernel's compilation)."""
        if self._live is not None:
            self._live.note_now(message, where)
        else:
            self.note(message, where)

    def take(self, buffer: Diagnostics) -> None:
        """Tell what a :meth:`buffer` collected, and keep its ``warn_once`` keys."""
        for text in buffer.messages:
            self.forward(text)
        self._once.update(buffer._once)

    def child(self) -> Diagnostics:
        """A quiet Diagnostics for a part of this run (a window of a long program): its
        ``warn_once`` keys are this one's, so a warning told once is not told again."""
        return Diagnostics(quiet=True, _once=self._once)

    def warn_once(self, key: str, message: str, where: Location | None = None) -> None:
        count = self._once.get(key, 0)
        self._once[key] = count + 1
        if count == 0:
            self.warn(message, where)

    def warned(self, key: str) -> bool:
        """True once :meth:`warn_once` has had ``key`` (a repeat prints nothing, so its
        location need not be built)."""
        return key in self._once

    @property
    def warnings(self) -> list[str]:
        return [m for m in self.messages if ": warning: " in m or m.startswith("warning: ")]
