"""Compile ``kernel.cpp`` against the installed Pinocchio, once per machine, and load it.

The ``pin`` wheel ships Pinocchio's headers and ``libpinocchio_default``; Eigen's headers come
from ``cmeel-eigen`` (a dependency of clic) or the system. The shared library is cached under
``$CLIC_NATIVE_DIR`` (default ``~/.cache/clic``), keyed by the source, the flags, Pinocchio's
version and the compiler, so it is rebuilt only when one of them changes. Concurrent processes
(``reproduce_paper.py --jobs 2``) wait on a file lock and build it once.

What can go wrong with a cache, and what happens then:

* a library is loaded only if its bytes match the SHA-256 recorded when it was built; a
  truncated, emptied or replaced file is rebuilt (or, if the cache cannot be written, reported),
  never mapped: mapping a truncated ELF file kills the process with SIGBUS. The verified bytes
  are loaded from a private in-memory file, so the cache file can change afterwards;
* the compiler runs in its own process group with a private ``TMPDIR``: on failure or Ctrl-C
  the whole group is killed and its temporary files removed, and the message gives its exit
  status or signal and the end of its output;
* a failed build is remembered (``clic_kernel_<key>.failed``): later runs fall back at once
  instead of compiling again. Delete that file, or set ``CLIC_NATIVE_REBUILD=1``, to retry;
* every problem with the cache folder is a :class:`~clic.errors.NativeUnavailableError` naming
  the folder and the fix (``backend="auto"`` then falls back to Python with one warning).
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
from ctypes import c_double, c_int, c_void_p
from functools import lru_cache
from pathlib import Path

from ..errors import NativeUnavailableError

__all__ = ["cache_dir", "library", "library_path"]

SOURCE = Path(__file__).with_name("kernel.cpp")
# the definitions Pinocchio's CMake config exports to its users (pinocchioTargets.cmake)
DEFINES = ["BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12",
           "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "NDEBUG"]
FLAGS = ["-O3", "-std=c++17", "-shared", "-fPIC", "-w"]
_FALLBACK = "or use backend='python'"


def _prefix() -> Path:
    """The install prefix holding Pinocchio's C++ headers and libraries (cmeel.prefix)."""
    import pinocchio

    for parent in Path(pinocchio.__file__).resolve().parents:
        if (parent / "include" / "pinocchio" / "config.hpp").exists():
            return parent
    raise NativeUnavailableError(
        f"Pinocchio's C++ headers are not next to {pinocchio.__file__}; install the 'pin' wheel "
        f"from PyPI (it ships them), {_FALLBACK}")


def _eigen_include(prefix: Path) -> Path:
    for cand in (prefix / "include" / "eigen3", Path(sysconfig.get_paths()["purelib"]) /
                 "cmeel.prefix" / "include" / "eigen3", Path("/usr/include/eigen3")):
        if (cand / "Eigen" / "Core").exists():
            return cand
    raise NativeUnavailableError(
        "Eigen's headers were not found: `pip install cmeel-eigen` (a clic dependency) or "
        f"`apt install libeigen3-dev`, {_FALLBACK}")


def _compiler() -> str:
    cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
    if not cxx:
        raise NativeUnavailableError(f"no C++ compiler (g++) on PATH: install one (apt install g++) "
                                     f"{_FALLBACK}")
    return cxx


def _command(out: Path) -> list[str]:
    prefix = _prefix()
    lib = prefix / "lib"
    return [_compiler(), *FLAGS, *(f"-D{d}" for d in DEFINES), str(SOURCE), "-o", str(out),
            f"-I{prefix / 'include'}", f"-I{_eigen_include(prefix)}", f"-L{lib}",
            "-lpinocchio_default", "-lboost_serialization", f"-Wl,-rpath,{lib}"]


def cache_dir() -> Path:
    """The kernel cache folder (``$CLIC_NATIVE_DIR`` or ``~/.cache/clic``), created if missing.

    Raises:
        NativeUnavailableError: if it is not a folder or cannot be created.

    """
    env = os.environ.get("CLIC_NATIVE_DIR")
    cache = Path(env) if env else Path.home() / ".cache" / "clic"
    where = f"CLIC_NATIVE_DIR={env}" if env else str(cache)
    if cache.exists() and not cache.is_dir():
        raise NativeUnavailableError(
            f"the kernel cache {where} is not a folder: point CLIC_NATIVE_DIR at a folder, "
            f"{_FALLBACK}")
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise NativeUnavailableError(
            f"the kernel cache {where} cannot be created ({exc.strerror}): point CLIC_NATIVE_DIR "
            f"at a writable folder, {_FALLBACK}") from None
    return cache


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _verified_bytes(target: Path) -> bytes | None:
    """The library's bytes if they match its recorded SHA-256, else None."""
    try:
        data = target.read_bytes()
        recorded = target.with_suffix(".sha256").read_text().strip()
    except OSError:
        return None
    return data if _digest(data) == recorded else None


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (out of memory? it needs about 4.5 GB)" if -code == signal.SIGKILL else ""
        return f"the compiler was killed by {name}{hint}"
    return f"the compiler exited with status {code}"


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    """Kill the compiler's whole process group (cc1plus outlives a killed driver)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(Exception):
        proc.wait(timeout=10)


def _compile(out: Path, cache: Path) -> None:
    """Run the compiler into ``out``; raise NativeUnavailableError with the reason on failure."""
    build_tmp = Path(tempfile.mkdtemp(prefix="clic-build-", dir=cache))
    env = {**os.environ, "TMPDIR": str(build_tmp)}
    log = build_tmp / "compiler.log"
    try:
        # output to a file, not a pipe: a killed driver's orphans (cc1plus) would hold a pipe
        # open, and we would wait on it instead of killing them
        with open(log, "w") as sink:
            proc = subprocess.Popen(_command(out), stdout=sink, stderr=subprocess.STDOUT,
                                    env=env, start_new_session=True)
        try:
            proc.wait()
        except BaseException:  # Ctrl-C while compiling: stop the whole group, then go on
            _kill_group(proc)
            raise
        output = log.read_text(errors="replace")
        if proc.returncode != 0:
            _kill_group(proc)
            tail = "\n".join(output.splitlines()[-15:])
            raise NativeUnavailableError(
                f"compiling {SOURCE.name} failed: {_describe_exit(proc.returncode)}"
                + (f":\n{tail}" if tail else " (no output)"))
    finally:
        shutil.rmtree(build_tmp, ignore_errors=True)


def library_path() -> Path:
    """Path of the compiled kernel for this source, Pinocchio and compiler (built if missing).

    Raises:
        NativeUnavailableError: no compiler or headers, an unusable cache folder, or a build
            that failed (now or before, see the module docstring).

    """
    import pinocchio

    cmd = _command(Path("OUT"))
    try:
        version = subprocess.run([cmd[0], "--version"], capture_output=True, text=True,
                                 check=True, timeout=60).stdout.splitlines()[0]
    except (OSError, subprocess.SubprocessError, IndexError) as exc:
        raise NativeUnavailableError(f"the C++ compiler {cmd[0]} does not run: {exc}") from None
    key = hashlib.sha256("\n".join([SOURCE.read_text(), " ".join(cmd), pinocchio.__version__,
                                    version, sys.platform]).encode()).hexdigest()[:16]
    cache = cache_dir()
    target = cache / f"clic_kernel_{key}.so"
    if _verified_bytes(target) is not None:
        return target
    failed = target.with_suffix(".failed")
    if failed.exists() and os.environ.get("CLIC_NATIVE_REBUILD") != "1":
        try:
            reason = json.loads(failed.read_text())["reason"]
        except (OSError, ValueError, KeyError, TypeError):
            reason = "reason unreadable"
        raise NativeUnavailableError(
            f"the kernel failed to build earlier ({reason}); delete {failed} or set "
            f"CLIC_NATIVE_REBUILD=1 to try again, {_FALLBACK}")
    try:
        lock = open(target.with_suffix(".lock"), "w")  # noqa: SIM115 (held while building)
    except OSError as exc:
        raise NativeUnavailableError(
            f"the kernel is not in the cache {cache} and the cache cannot be written "
            f"({exc.strerror}): point CLIC_NATIVE_DIR at a writable folder, {_FALLBACK}") from None
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if _verified_bytes(target) is not None:  # another process built it while we waited
            return target
        if target.exists():
            print(f"clic: the cached kernel {target} is damaged (its SHA-256 does not match); "
                  "rebuilding it", file=sys.stderr, flush=True)
        tmp = cache / f".clic_kernel_{key}.{os.getpid()}.tmp.so"
        print(f"clic: compiling the native kernel into {target} (once, two to four minutes)",
              file=sys.stderr, flush=True)
        try:
            _compile(tmp, cache)
            digest = _digest(tmp.read_bytes())
            side = tmp.with_suffix(".sha256")
            side.write_text(digest + "\n")
            side.replace(target.with_suffix(".sha256"))
            tmp.replace(target)  # atomic: readers never see a half-written library
        except NativeUnavailableError as exc:
            _remember_failure(failed, str(exc))
            raise
        except OSError as exc:
            raise NativeUnavailableError(
                f"cannot write the kernel into the cache {cache} ({exc}): point CLIC_NATIVE_DIR "
                f"at a writable folder, {_FALLBACK}") from None
        finally:
            tmp.unlink(missing_ok=True)
        failed.unlink(missing_ok=True)
    return target


def _remember_failure(marker: Path, reason: str) -> None:
    """Record a failed build, so that later runs do not compile again for minutes."""
    first = reason.splitlines()[0] if reason else "unknown"
    tmp = marker.with_name(f".{marker.name}.{os.getpid()}.tmp")
    with contextlib.suppress(OSError):
        tmp.write_text(json.dumps({"reason": first, "time": time.strftime("%Y-%m-%d %H:%M:%S"),
                                   "details": reason}))
        tmp.replace(marker)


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
    "clic_simulate": (c_int, [_P, _P, c_int, c_int, c_int, c_double, c_int, _P, _P, _P, _P, _P,
                              _P, c_int, _P, _P, _P, _P, _P, _P]),
}


def _open(path: Path) -> ctypes.CDLL:
    """Load the verified bytes of ``path`` from a private in-memory file (Linux), or the file."""
    data = _verified_bytes(path)
    if data is None:
        raise NativeUnavailableError(f"the cached kernel {path} changed while it was being loaded")
    if hasattr(os, "memfd_create") and Path("/proc/self/fd").is_dir():
        fd = os.memfd_create("clic_kernel", 0)  # kept open: the loader maps it
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        return ctypes.CDLL(f"/proc/self/fd/{fd}")
    return ctypes.CDLL(str(path))


@lru_cache(maxsize=1)
def library() -> ctypes.CDLL:
    """The loaded kernel with its function signatures (compiled on first use).

    Raises:
        NativeUnavailableError: no compiler, no headers, an unusable cache, a failed build, or
            a library that does not load.

    """
    path = library_path()
    try:
        lib = _open(path)
        for name, (res, args) in _SIGNATURES.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
    except (OSError, AttributeError) as exc:
        raise NativeUnavailableError(
            f"the cached kernel {path} does not load ({exc}); delete it to rebuild, "
            f"{_FALLBACK}") from None
    return lib
