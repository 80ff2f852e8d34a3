"""Compile ``kernel.cpp`` against the installed Pinocchio, once per machine, and load it.

The ``pin`` wheel ships Pinocchio's headers and ``libpinocchio_default``; Eigen's headers come
from ``cmeel-eigen`` (a dependency of clic) or the system. The shared library is cached under
``$CLIC_NATIVE_DIR`` (default ``~/.cache/clic``), keyed by the source, the flags, Pinocchio's
version and the compiler, so it is rebuilt only when one of them changes. Concurrent processes
(``reproduce_paper.py --jobs 2``) wait on a file lock and build it once.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
from ctypes import c_double, c_int, c_void_p
from functools import lru_cache
from pathlib import Path

from ..errors import NativeUnavailableError

__all__ = ["library", "library_path"]

SOURCE = Path(__file__).with_name("kernel.cpp")
# the definitions Pinocchio's CMake config exports to its users (pinocchioTargets.cmake)
DEFINES = ["BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
           "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "NDEBUG"]
FLAGS = ["-O3", "-std=c++17", "-shared", "-fPIC", "-w"]


def _prefix() -> Path:
    """The install prefix holding Pinocchio's C++ headers and libraries (cmeel.prefix)."""
    import pinocchio

    for parent in Path(pinocchio.__file__).resolve().parents:
        if (parent / "include" / "pinocchio" / "config.hpp").exists():
            return parent
    raise NativeUnavailableError(
        f"Pinocchio's C++ headers are not next to {pinocchio.__file__}; install the 'pin' wheel "
        "from PyPI (it ships them), or use backend='python'")


def _eigen_include(prefix: Path) -> Path:
    for cand in (prefix / "include" / "eigen3", Path(sysconfig.get_paths()["purelib"]) /
                 "cmeel.prefix" / "include" / "eigen3", Path("/usr/include/eigen3")):
        if (cand / "Eigen" / "Core").exists():
            return cand
    raise NativeUnavailableError(
        "Eigen's headers were not found: `pip install cmeel-eigen` (a clic dependency) or "
        "`apt install libeigen3-dev`, or use backend='python'")


def _compiler() -> str:
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if not cxx:
        raise NativeUnavailableError("no C++ compiler (g++) on PATH: install one (apt install g++) "
                                     "or use backend='python'")
    return cxx


def _command(out: Path) -> list[str]:
    prefix = _prefix()
    lib = prefix / "lib"
    return [_compiler(), *FLAGS, *(f"-D{d}" for d in DEFINES), str(SOURCE), "-o", str(out),
            f"-I{prefix / 'include'}", f"-I{_eigen_include(prefix)}", f"-L{lib}",
            "-lpinocchio_default", "-lboost_serialization", f"-Wl,-rpath,{lib}"]


def library_path() -> Path:
    """Path of the compiled kernel for this source, Pinocchio and compiler (built if missing)."""
    import pinocchio

    cmd = _command(Path("OUT"))
    try:
        version = subprocess.run([cmd[0], "--version"], capture_output=True, text=True,
                                 check=True).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError) as exc:
        raise NativeUnavailableError(f"the C++ compiler {cmd[0]} does not run: {exc}") from None
    key = hashlib.sha256("\n".join([SOURCE.read_text(), " ".join(cmd), pinocchio.__version__,
                                    version, sys.platform]).encode()).hexdigest()[:16]
    cache = Path(os.environ.get("CLIC_NATIVE_DIR", Path.home() / ".cache" / "clic"))
    cache.mkdir(parents=True, exist_ok=True)
    target = cache / f"clic_kernel_{key}.so"
    if target.exists():
        return target
    with open(cache / f"clic_kernel_{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if target.exists():  # another process built it while we waited
            return target
        tmp = cache / f"clic_kernel_{key}.{os.getpid()}.tmp.so"
        print(f"clic: compiling the native kernel into {target} (once, two to four minutes)",
              file=sys.stderr, flush=True)
        proc = subprocess.run(_command(tmp), capture_output=True, text=True)
        if proc.returncode != 0:
            tmp.unlink(missing_ok=True)
            tail = "\n".join(proc.stderr.splitlines()[-15:])
            raise NativeUnavailableError(f"compiling {SOURCE.name} failed:\n{tail}")
        tmp.replace(target)  # atomic: readers never see a half-written library
    return target


_P = c_void_p
_SIGNATURES = {
    "clic_last_error": (ctypes.c_char_p, []),
    "clic_robot_new": (c_void_p, [ctypes.c_char_p, c_int, _P, c_int, _P, c_int, _P, _P, c_int,
                                  _P, c_int, _P, c_int, _P]),
    "clic_robot_free": (None, [_P]),
    "clic_robot_set_assembly": (c_int, [_P, _P, _P, _P, c_int, c_int, _P]),
    "clic_robot_full_configuration": (c_int, [_P, _P, _P, _P]),
    "clic_robot_regressors": (c_int, [_P, _P, _P, _P, _P, _P, _P, _P]),
    "clic_robot_forward_dynamics": (c_int, [_P, _P, _P, _P, _P]),
    "clic_robot_frame_jacobian3": (c_int, [_P, _P, c_int, _P]),
    "clic_ctrl_new": (c_void_p, [_P, c_int, _P, c_double, _P, c_double, c_double, c_double,
                                 c_double, c_double, c_int, c_int, c_int, c_int, c_double, _P,
                                 _P, _P, _P, _P, _P, _P, _P]),
    "clic_ctrl_free": (None, [_P]),
    "clic_ctrl_reset": (c_int, [_P, c_double, _P]),
    "clic_ctrl_step": (c_int, [_P, c_double, _P, _P, _P]),
    "clic_ctrl_theta": (None, [_P, _P]),
    "clic_simulate": (c_int, [_P, _P, c_int, c_double, c_int, _P, _P, _P, _P, _P, c_int, _P,
                              _P, _P, _P, _P, _P]),
}


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The loaded kernel with its function signatures (compiled on first use).

    Raises:
        NativeUnavailableError: no compiler, no headers, or the compilation failed.

    """
    lib = ctypes.CDLL(str(library_path()))
    for name, (res, args) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    return lib
