"""The compiled backend: the per-tick model, the CLIC tick and the closed loop in C++.

``backend`` arguments across clic take ``"auto"`` (compiled when it can be built here, else the
Python reference implementation with one warning), ``"native"`` (compiled or an error saying
why not) and ``"python"``. Both backends compute the same numbers (tests/test_native.py).
"""

from __future__ import annotations

import warnings
from functools import lru_cache

from ..errors import InvalidGainError, NativeUnavailableError

__all__ = ["BACKENDS", "available", "use_native"]

BACKENDS = ("auto", "native", "python")
_warned = False  # the fallback warning was given


@lru_cache(maxsize=1)
def _probe() -> str | None:
    """None if the kernel loads, else why not."""
    from .build import library

    try:
        library()
    except NativeUnavailableError as exc:
        return str(exc)
    return None


def available() -> bool:
    """Whether the compiled kernel can be built and loaded on this machine."""
    return _probe() is None


def use_native(backend: str) -> bool:
    """Resolve a ``backend`` argument to compiled (True) or Python (False).

    Raises:
        InvalidGainError: for an unknown backend name.
        NativeUnavailableError: for ``"native"`` when the kernel cannot be built.

    """
    if backend not in BACKENDS:
        raise InvalidGainError(f"backend={backend!r}: use one of {', '.join(BACKENDS)}")
    if backend == "python":
        return False
    why = _probe()
    if why is None:
        return True
    if backend == "native":
        raise NativeUnavailableError(why)
    global _warned
    if not _warned:  # once per process, however many objects resolve "auto"
        _warned = True
        warnings.warn(f"clic: the compiled kernel is unavailable, using the Python backend ({why})",
                      RuntimeWarning, stacklevel=2)
    return False
