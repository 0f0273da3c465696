"""Whether numba's compiled paths may be used in this process (shared by every stage that
has a compiled kernel: the compensation's Newton loop, the program check's word scan).

numba is imported on first ask only (it costs ~0.3-0.6 s); ``POSTPROC_NUMBA=0`` (or
``no``, ``false``, ``off``) keeps every stage on its numpy path.
"""

from __future__ import annotations

import os

_FAILED = False


def numba_enabled() -> bool:
    """True when numba is importable and not switched off by ``POSTPROC_NUMBA``."""
    global _FAILED
    if _FAILED or os.environ.get("POSTPROC_NUMBA", "1").strip().lower() in ("0", "no",
                                                                            "false", "off"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        _FAILED = True
        return False
    return True


def cached(dispatcher) -> bool:
    """True when a numba ``dispatcher`` is compiled in this process or in numba's on-disk
    cache (its first call loads rather than compiles); True when that cannot be told."""
    try:
        if dispatcher.signatures:
            return True
        cache = getattr(dispatcher, "_cache", None)
        index = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
        return index is None or os.path.exists(index)
    except Exception:  # noqa: BLE001 - numba internals moved: do not guess
        return True


def compile_text_kernels() -> float:
    """Compile (or load) the text kernels, the program check's word scan and lookups and
    the reader's number reader, and cache them on disk; returns the seconds it took."""
    import time

    import numpy as np

    from postproc.emit import check
    from postproc.emit._scankernel import find_marks, scan
    from postproc.parse import fastlane
    from postproc.parse._numkernel import read_csv

    t0 = time.perf_counter()
    body = b"N10 G1 X1.5 Y-2. Z.25 F1000\n"
    size = len(body) // 2 + 1
    scan(np.frombuffer(body, dtype=np.uint8), check._POW10, check._CLASS,
         np.empty(size, np.int64), np.empty(size, np.uint8), np.empty(size),
         np.empty(size, np.int64), np.empty(size, np.int64), 0, 0, 0)
    read_csv(np.frombuffer(b"1.5,-2,3e2", dtype=np.uint8), np.empty(3), fastlane._POW10)
    b = np.frombuffer(body, dtype=np.uint8)
    b.flags.writeable = False  # (the type check.program_marks calls it with)
    find_marks(b, np.frombuffer(b"G1", dtype=np.uint8), np.zeros(1, np.int64),
               np.full(1, 2, np.int64), np.zeros(1, np.int64), np.zeros(256, np.bool_),
               np.empty(4, np.int64), np.empty(4, np.int64), np.empty(2, np.int64))
    return time.perf_counter() - t0
