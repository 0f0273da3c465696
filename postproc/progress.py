"""Progress on stderr (tqdm): only when stderr is a terminal and not ``-q``, and only for
work that lasts longer than ~2 s (tqdm's ``delay``), so pipes, logs and quick runs stay
clean."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


def _delay() -> float:
    """Seconds of work before a bar is drawn: 2, or ``POSTPROC_PROGRESS_DELAY``."""
    try:
        return float(os.environ.get("POSTPROC_PROGRESS_DELAY", "2"))
    except ValueError:
        return 2.0


DELAY_S = _delay()


def size_of(path) -> int | None:
    """The bytes of the file at ``path`` (None: it cannot be told; the reader says why)."""
    try:
        return os.stat(path).st_size
    except OSError:
        return None


def wanted(quiet: bool) -> bool:
    """Progress is shown on a terminal stderr, never with ``-q``."""
    if quiet:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _shape() -> dict:
    """tqdm's size options: follow the terminal, or 80 x 24 where it reports no size (a
    fresh pty: tqdm would then draw nothing)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except (AttributeError, ValueError, OSError):
        size = None
    if size is None or size.columns <= 0 or size.lines <= 0:
        return {"ncols": 80, "nrows": 24}
    return {"dynamic_ncols": True}


@contextmanager
def stage_bar(enabled: bool, poses_hint: str = "", diag=None) -> Iterator:
    """A bar over the four stages of one run; yields the ``on_stage(name)`` callback of
    :func:`postproc.pipeline.post_process_full` (None when disabled). ``diag`` (a
    ``Diagnostics``) prints its messages above the bar meanwhile."""
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    from postproc.pipeline import STAGES

    bar = tqdm(total=len(STAGES), unit="stage", delay=DELAY_S, file=sys.stderr,
               leave=False, **_shape(),
               bar_format="{desc} {n_fmt}/{total_fmt} stages [{elapsed}<{remaining}]")
    seen: list[str] = []

    def on_stage(name: str) -> None:
        bar.set_description_str(f"postproc: {name}{poses_hint}", refresh=False)
        if seen:
            bar.update(1)  # draws once DELAY_S have passed
        seen.append(name)

    with _messages_above(bar, diag):
        yield on_stage


@contextmanager
def _messages_above(bar, diag) -> Iterator[None]:
    """``diag``'s messages printed above ``bar`` (None: no diag) until the bar closes."""
    before = None if diag is None else diag.stream
    if diag is not None:
        diag.stream = _Above(bar)
    try:
        yield
    finally:
        if diag is not None:
            diag.stream.flush()
            diag.stream = before
        bar.close()


class PoseProgress:
    """What a streamed run tells its bar: the bytes of the file its first pass has read,
    then the poses its windows have written of all (each with its rate and time left)."""

    def __init__(self, bar) -> None:
        self.bar = bar
        self.writing = False

    def read(self, done: int, size: int) -> None:
        if self.bar.total != size:  # (a file that changed since the bar was made)
            self.bar.total = size
        self.bar.update(done - self.bar.n)

    def wrote(self, poses: int, total: int) -> None:
        if not self.writing:  # the second pass: poses, not bytes
            self.writing = True
            self.bar.set_description_str("postproc: writing", refresh=False)
            self.bar.unit, self.bar.unit_divisor = "pose", 1000
            self.bar.reset(total=total)
        self.bar.update(poses - self.bar.n)

    def on_stage(self, name: str) -> None:
        """The run went whole (windows refused): its stages (``post_process_full``'s
        ``on_stage``) in place of a count that no longer moves."""
        self.bar.set_description_str(f"postproc: posted whole: {name}", refresh=False)
        self.bar.reset(total=None)


class _Above:
    """A text stream whose lines are printed above the bar (a warning in the middle of
    a run does not break it)."""

    def __init__(self, bar) -> None:
        self.bar = bar
        self.line = ""

    def write(self, text: str) -> int:
        self.line += text
        while "\n" in self.line:
            head, self.line = self.line.split("\n", 1)
            self.bar.write(head, file=sys.stderr)
        return len(text)

    def flush(self) -> None:
        if self.line:
            self.bar.write(self.line, file=sys.stderr)
            self.line = ""


@contextmanager
def pose_bar(enabled: bool, diag=None, size: int | None = None) -> Iterator:
    """A bar over a streamed run (:class:`PoseProgress`; None when disabled): the file's
    bytes read, then the poses written of all, each with its rate and the time left.
    ``diag`` (a ``Diagnostics``) prints its messages above the bar meanwhile; ``size``:
    the CL file's bytes."""
    if not enabled:
        yield None
        return
    from tqdm import tqdm

    bar = tqdm(total=size, unit="B", unit_scale=True, unit_divisor=1024, delay=DELAY_S,
               file=sys.stderr, leave=False, desc="postproc: reading", **_shape())
    with _messages_above(bar, diag):
        yield PoseProgress(bar)


def file_bar(enabled: bool, total: int):
    """A bar over the files of a batch (None when disabled): files done, rate, time left."""
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="file", delay=DELAY_S, file=sys.stderr, leave=False,
                desc="postproc batch", **_shape())


def write_above(bar, text: str) -> None:
    """Print a line on stderr without breaking the bar."""
    if bar is None:
        print(text, file=sys.stderr)
    else:
        bar.write(text, file=sys.stderr)
