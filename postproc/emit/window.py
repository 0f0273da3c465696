"""A window of a longer program: what ``program_pieces`` takes and tells for it.

``postproc/windowed.py`` writes a long program window by window. Each window is emitted
from its own toolpath (a stretch of the whole path with a margin on each side); the text
kept is that of the rows from the CL pose ``rows[0]`` to the pose ``rows[1]`` (the whole
rest for the last window), with the header and start only in the first window and the
finish and footer only in the last.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class WindowMismatch(Exception):
    """A window cannot give the bytes of the whole program (``windowed`` then runs the
    path whole)."""


@dataclass
class Window:
    envelope: tuple  # emit.verify.safe_envelope of the whole path
    first: bool  # write the header and start
    last: bool  # write the finish and footer
    rows: tuple[int, int]  # poses (of this window's toolpath) whose rows are kept: [a, b)
    ordinal: int = 0  # block ordinal of the row of pose rows[0] (not the first window)
    context: object = None  # events.WriterContext at rows[0] (None: the first window)
    # told by program_pieces
    src: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (M,) pose
    starts: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (M,) byte
    ordinals: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (M,)
    next_context: object = None
    counts: object = None  # notes.EmitCounts of the window's own poses

    def row_of(self, src: np.ndarray, pose: int) -> int:
        """The motion row of ``pose``; WindowMismatch when the pose has none."""
        r = int(np.searchsorted(src, pose))
        if r >= src.size or int(src[r]) != pose:
            raise WindowMismatch(f"pose {pose} has no motion row of its own")
        return r

    def ordinal_of(self, src: np.ndarray, text_before: np.ndarray) -> int:
        """The ordinal the row of ``rows[0]`` would have with no header (the caller
        subtracts it from ``ordinal``)."""
        r = self.row_of(src, self.rows[0])
        return int(np.cumsum(text_before)[r]) + r

    def took(self, src: np.ndarray, starts: np.ndarray, ordinals: np.ndarray, writer) -> None:
        self.src, self.starts, self.ordinals = src, starts, ordinals
        self.next_context = writer.context()

    def start_of(self, pose: int) -> int:
        """Byte offset (in the window's text) where the row of ``pose`` begins."""
        return int(self.starts[self.row_of(self.src, pose)])

    def kept(self, data: bytes) -> tuple[bytes, int]:
        """The window's own text out of its whole text ``data``, and the ordinal the row
        after it has (the next window's ``ordinal``)."""
        begin = 0 if self.first else self.start_of(self.rows[0])
        if self.last:
            return data[begin:], 0
        r = self.row_of(self.src, self.rows[1])
        return data[begin:int(self.starts[r])], int(self.ordinals[r])
