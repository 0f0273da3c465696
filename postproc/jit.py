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
