"""The record of a closed-loop run: its time series, parameters and metrics, and its file.

A :class:`Result` is saved as a ``.npz`` (a zip of ``.npy`` arrays, no pickle): every series,
``theta_true``, ``params`` as JSON text, ``schema`` and ``digest`` (a SHA-256 of every other
member's name, dtype, shape and bytes). :meth:`Result.load` checks a file before it trusts
it: a regular file (not a device or a FIFO), the archive, the member list, every array header
against the size the archive declares for it (a header may not ask for more memory than its
data holds), the shapes (one row per tick in every series), the total size against the memory
available, each member's CRC while it is read, and the digest over all of them. Anything wrong
is one :class:`~clic.errors.ResultFileError` naming the file and the problem, whatever the
damage (a flipped byte in the central directory, in the compressed data, a member compressed
with bzip2 or lzma is read).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ResultFileError
from ..util.arguments import available_memory
from ..util.files import atomic_write, open_regular
from .metrics import compute_metrics, relative_error
from .recording import REQUIRED

__all__ = ["REQUIRED", "SCHEMA", "Result"]

#: the file format written by :meth:`Result.save` (1: without theta_plant and digest)
SCHEMA = "clic.result/2"  # the files' format name: not a module path, never renamed
# deflate cannot expand data by more than about 1032:1; a member claiming more is forged
_DEFLATE_MAX_RATIO = 1100
_READ_CHUNK = 1 << 22  # [bytes]


def _digest(arrays: dict[str, NDArray]) -> str:
    """SHA-256 of every member but the digest: its name, dtype, shape and bytes, by name."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        if name == "digest":
            continue
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _npy_header(fh: Any) -> tuple[tuple[int, ...], bool, np.dtype]:
    """Shape, Fortran order and dtype from the header of a ``.npy`` stream (left after it)."""
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(fh)
    return np.lib.format.read_array_header_2_0(fh)


@dataclass
class Result:
    """Every time series of a run, its parameters, and its metrics.

    Attributes:
        series: name -> array with one row per logged tick (``t``, ``q``, ``dq``, ``ddq`` (the
            acceleration at t_k just before the torque update, with u_{k-1} held), ``u``,
            ``tau_e``, ``f_e``, ``q_d``, ``q_r``, ``e`` (impedance error (5)), ``e2``,
            ``theta_hat``, plus what the controller logs: ``lambda_min``, ``beta``, ...). With
            ``log_every = k`` (``params["log_every"]``) every k-th tick and the last are kept.
        theta_true: the plant's true parameters in the controller's parametrisation at the
            end of the run (the ``theta_plant`` series holds them at every tick: a payload or
            scaled inertias move them; ``params["theta_truth"]`` and ``params["unmodelled"]``
            say what they leave out, such as armature or Coulomb friction).
        params: JSON-serialisable description (robot, controller, rate, gains, T_e, and
            ``metrics``: the metrics of the full-rate signal, computed during the run).

    """

    series: dict[str, NDArray[np.float64]]
    theta_true: NDArray[np.float64]
    params: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str) -> NDArray[np.float64]:
        series = self.__dict__.get("series", {})
        if name in series:
            return series[name]
        raise AttributeError(f"Result has no series {name!r}; it has {sorted(series)}")

    @property
    def T_e(self) -> float | None:
        """[s] excitation instant (None if never found or not applicable)."""
        return self.params.get("T_e")

    @property
    def theta_error(self) -> NDArray[np.float64]:
        """||theta_hat - theta|| / ||theta|| at every logged tick, theta the plant's truth then.

        The truth is the logged ``theta_plant`` (the plant's parameters in the controller's
        base; ``params["theta_truth"]`` says what it leaves out), or ``theta_true`` for a file
        written before it was logged. NaN where there is no truth to compare with.
        """
        truth = self.series.get("theta_plant", np.broadcast_to(self.theta_true,
                                                               self.theta_hat.shape))
        return np.array([np.nan if (r := relative_error(th, tr)) is None else r
                         for th, tr in zip(self.theta_hat, truth, strict=True)])

    def metrics(self) -> dict[str, float | None]:
        """The figures of merit of :mod:`clic.sim.metrics`, on every tick of the run.

        A simulation stores them in ``params["metrics"]`` as it runs (so they hold for the
        full-rate signal even when the log is decimated); otherwise they are computed from the
        logged series.
        """
        stored = self.params.get("metrics")
        if isinstance(stored, dict):
            return dict(stored)
        s = self.series
        return compute_metrics(s["t"], s["e"], s["u"], s["theta_hat"],
                               s.get("theta_plant", self.theta_true), self.T_e)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a ``.npz`` (no pickle) atomically: every series, ``theta_true``, ``params``.

        Raises:
            OutputPathError: if the file cannot be written (its folder is read-only, ...).

        """
        path = Path(path)
        members = {**self.series, "theta_true": np.asarray(self.theta_true, dtype=float),
                   "params": np.array(json.dumps(self.params)), "schema": np.array(SCHEMA)}
        with atomic_write(path) as fh:
            np.savez_compressed(fh, **members, digest=np.array(_digest(members)))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str], max_bytes: int | None = None) -> Result:
        """Read and check a file written by :meth:`save`.

        Args:
            path: the ``.npz`` file.
            max_bytes: refuse files whose arrays need more memory than this (default: half
                of the memory available now).

        Raises:
            ResultFileError: if the file is missing, not a zip archive, truncated, corrupt,
                of another schema, missing a series, or has series of inconsistent lengths.

        """
        path = Path(path)
        limit = available_memory() // 2 if max_bytes is None else int(max_bytes)
        what = "result file"
        try:
            with open_regular(path, what, max(limit, 1 << 20), ResultFileError) as fh, \
                    zipfile.ZipFile(fh) as archive:
                return cls._from_archive(archive, path, limit)
        except ResultFileError:
            raise
        except zipfile.BadZipFile as exc:
            raise ResultFileError(f"{what} {path} is truncated or corrupt ({exc})") from None
        except MemoryError:
            raise ResultFileError(f"{what} {path} needs more memory than is available") from None
        except Exception as exc:  # a damaged archive makes zipfile raise whatever it meets
            raise ResultFileError(f"{what} {path} is corrupt or unreadable "
                                  f"({type(exc).__name__}: {exc})") from None

    @classmethod
    def _from_archive(cls, archive: zipfile.ZipFile, path: Path, limit: int) -> Result:
        def bad(why: str) -> ResultFileError:
            return ResultFileError(f"result file {path}: {why}")

        infos = {i.filename.removesuffix(".npy"): i for i in archive.infolist()}
        missing = [k for k in ("params", "theta_true", *REQUIRED) if k not in infos]
        if missing:
            raise bad(f"not a clic result (missing {', '.join(missing)}); it holds "
                      f"{', '.join(sorted(infos)) or 'nothing'}")
        headers = {name: cls._header(archive, info, bad) for name, info in infos.items()}
        total = sum(info.file_size for info in infos.values())
        if total > limit:
            raise bad(f"its arrays need {total / 2**30:.2f} GiB of memory, more than the "
                      f"{limit / 2**30:.2f} GiB allowed; pass max_bytes= to load it anyway")
        rows = headers["t"][0]
        if len(rows) != 1 or rows[0] < 1:
            raise bad(f"series 't' has shape {rows}, expected (ticks,)")
        ticks = rows[0]
        for name, (shape, dtype) in headers.items():
            if name in ("params", "schema", "digest"):
                if shape != () or dtype.kind != "U":
                    raise bad(f"member {name!r} is not a text scalar")
            elif dtype != np.float64:
                raise bad(f"series {name!r} has dtype {dtype}, expected float64")
            elif name != "theta_true" and (len(shape) not in (1, 2) or shape[0] != ticks):
                raise bad(f"series {name!r} has shape {shape} but 't' has {ticks} ticks")
        p = headers["theta_true"][0]
        if len(p) != 1 or headers["theta_hat"][0][1:] != p:
            raise bad(f"theta_hat has shape {headers['theta_hat'][0]} and theta_true {p}")
        if "theta_plant" in headers and headers["theta_plant"][0][1:] != p:
            raise bad(f"theta_plant has shape {headers['theta_plant'][0]} and theta_true {p}")
        arrays = {name: cls._read(archive, infos[name], *headers[name]) for name in infos}
        schema = str(arrays.pop("schema", SCHEMA))
        if schema.split("/")[0] != SCHEMA.split("/")[0]:
            raise bad(f"schema {schema!r}, expected {SCHEMA!r}")
        digest = arrays.pop("digest", None)
        if digest is not None and str(digest) != _digest({**arrays, "schema": np.array(schema)}):
            raise bad("its arrays do not match the digest written with them (the file was "
                      "changed after it was saved)")
        try:
            params = json.loads(str(arrays.pop("params")))
        except json.JSONDecodeError as exc:
            raise bad(f"its params are not valid JSON ({exc})") from None
        if not isinstance(params, dict):
            raise bad("its params are not a JSON object")
        theta_true = arrays.pop("theta_true")
        return cls(arrays, theta_true, params)

    @staticmethod
    def _header(archive: zipfile.ZipFile, info: zipfile.ZipInfo, bad: Any
                ) -> tuple[tuple[int, ...], np.dtype]:
        """Shape and dtype of a member, checked against the size the archive declares."""
        name = info.filename
        if info.compress_type == zipfile.ZIP_DEFLATED:
            plausible = info.file_size <= _DEFLATE_MAX_RATIO * max(info.compress_size, 1)
        elif info.compress_type == zipfile.ZIP_STORED:
            plausible = info.file_size == info.compress_size
        else:  # bzip2, lzma: no useful bound on the ratio (the total is bounded by the limit)
            plausible = True
        if not plausible:
            raise bad(f"member {name!r} claims {info.file_size} bytes from {info.compress_size}: "
                      "the archive is corrupt")
        with archive.open(info) as fh:
            try:
                shape, fortran, dtype = _npy_header(fh)
            except zipfile.BadZipFile:
                raise
            except Exception as exc:  # numpy's header parser raises ValueError, TokenError, ...
                raise bad(f"member {name!r} has an unreadable array header ({exc})") from None
            offset = fh.tell()
        if fortran or dtype.hasobject:
            raise bad(f"member {name!r} is not a plain C-ordered array")
        need = offset + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
        if need != info.file_size:
            raise bad(f"member {name!r} declares shape {shape} ({need} bytes) but holds "
                      f"{info.file_size} bytes")
        return tuple(int(s) for s in shape), dtype

    @staticmethod
    def _read(archive: zipfile.ZipFile, info: zipfile.ZipInfo, shape: tuple[int, ...],
              dtype: np.dtype) -> NDArray:
        """Read a checked member in chunks (memory grows with the data actually there)."""
        out = np.empty(shape, dtype=dtype)
        view = memoryview(out.reshape(-1).view(np.uint8)) if out.size else memoryview(b"")
        with archive.open(info) as fh:
            _npy_header(fh)
            pos = 0
            while pos < len(view):
                got = fh.readinto(view[pos:pos + _READ_CHUNK])
                if not got:
                    raise EOFError(f"member {info.filename!r} ends after {pos} of {len(view)} bytes")
                pos += got
            if fh.read(1):  # reading on to the end also verifies the member's checksum
                raise EOFError(f"member {info.filename!r} holds more than its header says")
        return out

    def __repr__(self) -> str:
        p = self.params
        return (f"Result(robot={p.get('robot')!r}, controller={p.get('controller')!r}, "
                f"rate={p.get('rate_hz')} Hz, ticks={self.series['t'].size})")
