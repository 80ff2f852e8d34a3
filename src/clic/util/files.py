"""Writing output files so that nothing under a final name is ever half-written.

Every file clic writes (results, metrics, reports, figures, pages, benchmarks) goes through
:func:`atomic_write`: the bytes go to a hidden temporary file in the same folder, are flushed to
disk, and the file is renamed into place, so an interruption (Ctrl-C, SIGKILL, a full disk)
leaves either the old file or the new one, never a truncated one. Scripts check their output
paths with :func:`check_output_file` / :func:`check_output_dir` before any simulation runs.
"""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from ..errors import ClicError, OutputPathError

__all__ = ["TEMP_PREFIX", "atomic_write", "check_output_dir", "check_output_file",
           "open_regular", "read_regular", "remove_stale_temporaries", "write_text", "write_with"]

#: temporary files start with this (and end in ``.tmp``), so a batch can clean up after a kill
TEMP_PREFIX = ".clic-tmp-"


def open_regular(path: str | os.PathLike[str], what: str, max_bytes: int,
                 error: type[ClicError]) -> IO[bytes]:
    """Open ``path`` for reading if it is a regular file of at most ``max_bytes``.

    A device (``/dev/zero``), a FIFO, a socket or a folder is refused before anything is read
    (a FIFO is opened without blocking, and checked again once open).

    Raises:
        error: naming the file and what it is instead (missing, a folder, not a regular
            file, too large), as ``error`` (a ClicError subclass of the caller's).

    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error(f"{what} {path} does not exist: check the path") from None
    except IsADirectoryError:
        raise error(f"{what} {path} is a folder, not a regular file") from None
    except OSError as exc:
        raise error(f"{what} {path} cannot be opened ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = ("a folder" if stat.S_ISDIR(info.st_mode) else "a FIFO" if
                    stat.S_ISFIFO(info.st_mode) else "a device" if stat.S_ISCHR(info.st_mode)
                    or stat.S_ISBLK(info.st_mode) else "a socket" if stat.S_ISSOCK(info.st_mode)
                    else "something else")
            raise error(f"{what} {path} is {kind}, not a regular file")
        if info.st_size > max_bytes:
            raise error(f"{what} {path} holds {info.st_size / 2**20:.1f} MB, more than the "
                        f"{max_bytes / 2**20:.1f} MB accepted")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_regular(path: str | os.PathLike[str], what: str, max_bytes: int,
                 error: type[ClicError]) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (see :func:`open_regular`)."""
    chunks, size = [], 0
    with open_regular(path, what, max_bytes, error) as fh:
        # in chunks until the end, whatever st_size says (a /proc file says 0; read(n) would
        # preallocate n)
        while size <= max_bytes:
            chunk = fh.read(min(1 << 20, max_bytes + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    if size > max_bytes:  # it grew while being read
        raise error(f"{what} {path} holds more than the {max_bytes / 2**20:.1f} MB accepted")
    return b"".join(chunks)


def _temp_name(path: Path, keep_suffix: bool) -> Path:
    """A hidden temporary name next to ``path``, ending in ``.tmp``.

    ``keep_suffix``: ``.tmp`` then the final suffix, for writers that read it (savefig); a file
    a SIGKILL leaves behind then still matches ``*.png``, so only those writers keep it.
    """
    if keep_suffix:
        return path.with_name(f"{TEMP_PREFIX}{path.stem}.{os.getpid()}.tmp{path.suffix}")
    return path.with_name(f"{TEMP_PREFIX}{path.name}.{os.getpid()}.tmp")


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"cannot create the folder of {path} ({exc.strerror})") from None


def _commit(tmp: Path, path: Path) -> None:
    """Flush ``tmp`` to disk and rename it over ``path``."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


@contextlib.contextmanager
def _replacing(path: Path, keep_suffix: bool = False) -> Iterator[Path]:
    """A temporary path next to ``path``, renamed over it when the block succeeds."""
    _make_parent(path)
    tmp = _temp_name(path, keep_suffix)
    try:
        yield tmp
        _commit(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise OutputPathError(f"cannot write {path} ({exc.strerror or exc})") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success it replaces ``path`` atomically.

    On any exception (KeyboardInterrupt included) the temporary file is removed and ``path``
    is left as it was.

    Raises:
        OutputPathError: if the folder cannot be created or written.

    """
    with _replacing(Path(path)) as tmp, open(tmp, mode) as fh:
        yield fh


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_write(path, "w") as fh:
        fh.write(text)
    return Path(path)


def write_with(path: str | os.PathLike[str], writer: Callable[[Path], object]) -> Path:
    """Let ``writer(tmp_path)`` write a file, then rename it into place atomically.

    For writers that take a path rather than an open file (matplotlib's ``savefig``); the
    temporary path keeps the final suffix.
    """
    path = Path(path)
    with _replacing(path, keep_suffix=True) as tmp:
        writer(tmp)
    return path


def _probe_dir(folder: Path, what: str) -> None:
    """Create ``folder`` if needed and prove it is writable by creating a file in it."""
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(f"{what}: {parent} is a file, not a folder; choose another path")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f"{TEMP_PREFIX}probe.{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputPathError(f"{what}: cannot write into {folder} ({exc.strerror}); choose "
                              "a writable folder") from None


def check_output_file(path: str | os.PathLike[str], what: str = "output file") -> Path:
    """Check, before any work, that ``path`` can be written as a file; returns it.

    Raises:
        OutputPathError: if it is a folder, lies under a file, or its folder is not writable.

    """
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{what} {path} is a folder: give a file name")
    _probe_dir(path.parent, f"{what} {path}")
    return path


def check_output_dir(path: str | os.PathLike[str], what: str = "output folder") -> Path:
    """Check, before any work, that ``path`` is (or can be created as) a writable folder.

    Raises:
        OutputPathError: if it is a file, lies under a file, or is not writable.

    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{what} {path} is a file: give a folder")
    _probe_dir(path, f"{what} {path}")
    return path


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> int:
    """Remove temporary files a killed writer left in ``folder``; returns how many."""
    count = 0
    for tmp in Path(folder).glob(f"{TEMP_PREFIX}*.tmp*"):  # ours: the pid is in the name
        with contextlib.suppress(OSError):
            tmp.unlink()
            count += 1
    return count
