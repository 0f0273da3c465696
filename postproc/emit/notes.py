"""The emitter's notes (and its one counted warning): what it wrote other than one
block per CL move, counted.

A whole program's emitter tells them as it goes (``program_pieces``). A program written
window by window (``postproc/windowed.py``) counts them over each window's own poses
(``Window.counts``) and tells the sums once at the end, so the machinist reads the same
lines either way.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from postproc.diagnostics import Diagnostics


@dataclass
class EmitCounts:
    """Counts of one program (or one window's own poses)."""

    planes: int = 0  # indexed runs written in tilted work planes
    arcs: int = 0  # CL arcs
    arcs_written: int = 0  # ... written as circular blocks
    arc_blocks: int = 0  # the circular blocks
    arcs_as_points: int = 0  # CL arcs written as points because the joints are compensated
    slowed: int = 0  # feed moves slowed to the profile's axis speeds or feed (a warning)
    reconfigurations: int = 0  # retract-rotate-re-engage sequences at rotary limits
    reorientations: int = 0  # CL rapids written as retract, turn, approach
    expanded_holes: int = 0  # drilled holes written as G0/G1 moves
    cycle_holes: int = 0  # drilled holes

    def __add__(self, other: EmitCounts) -> EmitCounts:
        return EmitCounts(*(a + b for a, b in zip(dataclasses.astuple(self),
                                                   dataclasses.astuple(other), strict=True)))


def own_count(poses: np.ndarray, rows: tuple[int, int] | None) -> int:
    """How many of ``poses`` (indices of CL poses) lie in ``rows`` [a, b) (None: all)."""
    poses = np.asarray(poses, dtype=np.int64)
    if rows is None:
        return int(poses.size)
    return int(np.count_nonzero((poses >= rows[0]) & (poses < rows[1])))


def planes_note(counts: EmitCounts) -> list[str]:
    return [f"{counts.planes} indexed runs written in tilted work planes"] if counts.planes \
        else []


def arcs_note(counts: EmitCounts) -> list[str]:
    if counts.arcs_as_points:
        return [f"{counts.arcs_as_points} CL arcs written as points: compensated joints are "
                "not circles of the axes"]
    if not counts.arcs:
        return []
    left = counts.arcs - counts.arcs_written
    return [f"{counts.arcs_written} of {counts.arcs} CL arcs written as {counts.arc_blocks} "
            "circular blocks" + (f"; {left} as points (rotary axes moving, plane not "
                                 "principal or not allowed, or in a tilted work plane)"
                                 if left else "")]


def slowed_warning(counts: EmitCounts) -> list[str]:
    return [f"{counts.slowed} feed moves slowed to the profile's maximum axis speeds or "
            "feed"] if counts.slowed else []


def closing_notes(counts: EmitCounts) -> list[str]:
    """The notes told after the program's text is made."""
    out = []
    if counts.reconfigurations:
        out.append(f"{counts.reconfigurations} retract-rotate-re-engage sequences at rotary "
                   "limits")
    if counts.reorientations:
        out.append(f"{counts.reorientations} CL rapids that turn the rotary axes written as "
                   "retract, turn, approach (a joint move would swing the tool off the CAM's "
                   "straight rapid)")
    if counts.expanded_holes:
        out.append(f"{counts.expanded_holes} of {counts.cycle_holes} drilled holes expanded "
                   "to G0/G1 moves")
    return out


def tell(counts: EmitCounts, diag: Diagnostics) -> None:
    """Every note and warning of ``counts``, in the order a whole program's emitter
    tells them."""
    for text in planes_note(counts) + arcs_note(counts):
        diag.note(text)
    for text in slowed_warning(counts):
        diag.warn(text)
    for text in closing_notes(counts):
        diag.note(text)
