"""The compiled backend: the per-tick model, the CLIC tick and the closed loop in C++.

The kernel (``kernel.hpp`` and the ``.cpp`` files beside this module) is the extension module
``clic.native._kernel``, built by scikit-build-core when clic is installed; nothing compiles at
import or run time. An install without a C++ compiler (or with ``CLIC_DISABLE_NATIVE=1``) is
pure Python.

``backend`` arguments across clic take ``"auto"`` (compiled when the kernel is installed, else
the Python reference implementation with one warning per process, naming the cause),
``"native"`` (compiled or a :class:`~clic.errors.NativeUnavailableError` saying why not) and
``"python"``. Both backends compute the same numbers (tests/test_native.py).

Before the kernel is imported its file is checked to be a whole ELF library (a truncated one
would kill the interpreter with SIGBUS when mapped), and its Pinocchio version against the
installed one (the kernel is compiled against pin's C++ ABI).
"""

from __future__ import annotations

import importlib.util
import os
import struct
import sys
import warnings
from functools import lru_cache
from pathlib import Path
from types import ModuleType

from ..errors import NativeUnavailableError, UnknownNameError

__all__ = ["BACKENDS", "available", "kernel", "use_native"]

BACKENDS = ("auto", "native", "python")
_REINSTALL = ("reinstall clic where a C++ compiler is found (pip install -v -e . shows the build), "
              "or use backend='python'")
_warned = False  # the fallback warning was given


def elf_is_whole(path: Path) -> bool:
    """Whether a 64-bit little-endian ELF file holds every byte its headers point to.

    Mapping a segment past the end of a truncated library raises SIGBUS in the loader, which
    no Python code can catch: check the program and section headers against the file size
    first. Files that are not 64-bit little-endian ELF (other platforms) are not judged here.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(64)
            size = os.fstat(fh.fileno()).st_size
            if len(head) < 64 or head[:4] != b"\x7fELF":
                return False
            if head[4] != 2 or head[5] != 1:
                return True
            phoff, shoff = struct.unpack_from("<QQ", head, 32)
            phentsize, phnum, shentsize, shnum = struct.unpack_from("<HHHH", head, 54)
            if phoff + phentsize * phnum > size or shoff + shentsize * shnum > size:
                return False
            fh.seek(phoff)
            table = fh.read(phentsize * phnum)
    except OSError:
        return False
    for k in range(phnum):
        p_type, _, p_offset = struct.unpack_from("<IIQ", table, k * phentsize)
        p_filesz = struct.unpack_from("<Q", table, k * phentsize + 32)[0]
        if p_type == 1 and p_offset + p_filesz > size:  # PT_LOAD
            return False
    return True


@lru_cache(maxsize=1)
def _load() -> tuple[ModuleType | None, str | None]:
    """(the kernel module, None), or (None, why it is unavailable)."""
    if os.environ.get("CLIC_DISABLE_NATIVE") == "1":
        return None, "the compiled kernel is disabled (CLIC_DISABLE_NATIVE=1)"
    spec = importlib.util.find_spec("clic.native._kernel")
    if spec is None or spec.origin is None:
        return None, f"clic was installed without its compiled kernel; {_REINSTALL}"
    if sys.platform.startswith("linux") and not elf_is_whole(Path(spec.origin)):
        return None, (f"the compiled kernel {spec.origin} is damaged (not a whole library file); "
                      f"{_REINSTALL}")
    try:  # load the very file checked above
        module = importlib.util.module_from_spec(spec)
        assert spec.loader is not None
        spec.loader.exec_module(module)
    except ImportError as exc:
        return None, f"the compiled kernel {spec.origin} does not load ({exc}); {_REINSTALL}"
    sys.modules[spec.name] = module
    import pinocchio

    if module.PINOCCHIO_VERSION != pinocchio.__version__:
        return None, (f"the compiled kernel was built against pin {module.PINOCCHIO_VERSION} but "
                      f"pin {pinocchio.__version__} is installed; {_REINSTALL}")
    return module, None


def kernel() -> ModuleType:
    """The kernel module ``clic.native._kernel``.

    Raises:
        NativeUnavailableError: naming why it is not there (or not usable) and the fix.

    """
    module, why = _load()
    if module is None:
        raise NativeUnavailableError(why)
    return module


def available() -> bool:
    """Whether the compiled kernel is installed and usable here."""
    return _load()[0] is not None


def _caller_stacklevel() -> int:
    """The stacklevel of warnings.warn that points at the first frame outside clic."""
    package = str(Path(__file__).resolve().parents[1])
    frame, level = sys._getframe(1), 1
    while frame is not None and str(Path(frame.f_code.co_filename).resolve()).startswith(package):
        frame, level = frame.f_back, level + 1
    return level


def use_native(backend: str) -> bool:
    """Resolve a ``backend`` argument to compiled (True) or Python (False).

    Raises:
        UnknownNameError: for an unknown backend name.
        NativeUnavailableError: for ``"native"`` when the kernel is not usable here.

    """
    if backend not in BACKENDS:
        raise UnknownNameError(f"backend={backend!r}: use one of {', '.join(BACKENDS)}")
    if backend == "python":
        return False
    module, why = _load()
    if module is not None:
        return True
    if backend == "native":
        raise NativeUnavailableError(why)
    global _warned
    if not _warned:  # once per process, however many objects resolve "auto"
        _warned = True
        warnings.warn(f"clic: using the Python backend: {why}", RuntimeWarning,
                      stacklevel=_caller_stacklevel())
    return False
