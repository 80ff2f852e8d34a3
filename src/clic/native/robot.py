"""The compiled twin of a :class:`clic.model.Robot`: the same model, evaluated in C++.

Built from the Python robot (its Pinocchio model serialised, its closure point frames, base
columns and current assembly), so both evaluate the same function; ``tests/test_native.py``
checks them against each other. Only the per-tick quantities are compiled: the regressors
(Slotine-Li, momentum, remaining) on the base columns, the full configuration and the forward
dynamics. Everything else (base parameters, parametrisations, checks) stays in Python.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import (
    AssemblyError,
    ClicError,
    FrameNotFoundError,
    NonFiniteError,
    SimulationError,
    SingularInertiaError,
)
from ..model import Robot
from ..validation import as_vector, finite_output
from .build import library

__all__ = ["KernelError", "NativeRobot", "check"]


class KernelError(ClicError, RuntimeError):
    """The compiled kernel failed in a way the Python reference cannot (a bug: please report)."""


# the kernel's status codes (kernel.cpp, enum Status) and the errors they stand for
_ERRORS: dict[int, type[ClicError]] = {
    1: AssemblyError, 2: SimulationError, 3: SimulationError, 4: NonFiniteError,
    5: SingularInertiaError, 6: FrameNotFoundError, 7: KernelError,
}


def _ints(values: ArrayLike) -> NDArray[np.intc]:
    return np.ascontiguousarray(np.asarray(values, dtype=np.intc).ravel())


def ptr(a: NDArray) -> int:
    """Address of a C-contiguous array's data (kept alive by the caller)."""
    assert a.flags.c_contiguous
    return a.ctypes.data


def check(status: int) -> None:
    """Raise the clic error matching a kernel status code (0: nothing)."""
    if status == 0:
        return
    msg = library().clic_last_error().decode()
    error = _ERRORS.get(status)
    if error is None:
        raise KernelError(f"native kernel: {msg} (unknown status {status})")
    raise error(msg)


class NativeRobot:
    """C++ evaluation of ``robot``'s per-tick model quantities (an independent assembly state).

    Args:
        robot: the Python model; it is read, never modified.

    Raises:
        NativeUnavailableError: if the kernel cannot be compiled or loaded here.

    """

    def __init__(self, robot: Robot) -> None:
        lib = self._lib = library()
        self.robot, self.n, self.nv = robot, robot.n, robot.nv
        closures = robot.closures
        pairs = _ints(closures.pairs if closures is not None else [])
        ind, pas = _ints(robot._ind), _ints(robot._pas)
        damping = np.ascontiguousarray(robot.damping, dtype=float)
        fric, ii, fi = _ints(robot._friction_joints), _ints(robot._ii), _ints(robot._fi)
        self.pb = ii.size + fi.size
        self._keep = (ind, pas, pairs, damping, fric, ii, fi)
        txt = robot.model.saveToString().encode()
        h = lib.clic_robot_new(txt, self.n, ptr(ind), pas.size, ptr(pas), pairs.size // 2,
                               ptr(pairs), ptr(damping), fric.size, ptr(fric), ii.size, ptr(ii),
                               fi.size, ptr(fi))
        if not h:
            raise RuntimeError(f"native kernel: {lib.clic_last_error().decode()}")
        self.handle = h
        asm = robot._ref_asm
        q, x = np.ascontiguousarray(asm.q), np.ascontiguousarray(asm.x)
        S, J = np.ascontiguousarray(asm.S), np.ascontiguousarray(asm.Jp_pinv)
        rows, cols = (J.shape if J.size else (0, 0))
        check(lib.clic_robot_set_assembly(h, ptr(q), ptr(x), ptr(S), rows, cols,
                                          ptr(J) if J.size else None))
        self._Y = np.empty((self.n, self.pb))
        self._Yp = np.empty((self.n, self.pb))
        self._Yo = np.empty((self.n, self.pb))

    def __del__(self) -> None:
        h = getattr(self, "handle", None)
        if h:
            self._lib.clic_robot_free(h)
            self.handle = None

    def _vec(self, name: str, value: ArrayLike) -> NDArray[np.float64]:
        return np.ascontiguousarray(as_vector(name, value, self.n))

    def _regressors(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike,
                    with_W: bool) -> None:
        """Fill _Y (and, ``with_W``, _Yp and _Yo) at the given state."""
        q, dq = self._vec("q", q), self._vec("dq", dq)
        phi1, phi2 = self._vec("phi1", phi1), self._vec("phi2", phi2)
        check(self._lib.clic_robot_regressors(
            self.handle, ptr(q), ptr(dq), ptr(phi1), ptr(phi2), ptr(self._Y),
            ptr(self._Yp) if with_W else None, ptr(self._Yo) if with_W else None))
        for name, out in (("regressor", self._Y), ("momentum_regressor", self._Yp),
                          ("remaining_regressor", self._Yo))[:3 if with_W else 1]:
            finite_output(name, out, q, dq)

    def regressors(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike
                   ) -> tuple[NDArray, NDArray, NDArray]:
        """Slotine-Li Y, momentum Y_p and remaining Y_o on the base parameters (copies)."""
        self._regressors(q, dq, phi1, phi2, True)
        return self._Y.copy(), self._Yp.copy(), self._Yo.copy()

    def regressor(self, q: ArrayLike, dq: ArrayLike, phi1: ArrayLike, phi2: ArrayLike) -> NDArray:
        """Slotine-Li regressor on the base parameters, as :meth:`Robot.regressor`."""
        self._regressors(q, dq, phi1, phi2, False)
        return self._Y.copy()

    def full_configuration(self, q: ArrayLike) -> tuple[NDArray, NDArray]:
        """Tree configuration x and tangent map S at q."""
        q = self._vec("q", q)
        x, S = np.empty(self.nv), np.empty((self.nv, self.n))
        check(self._lib.clic_robot_full_configuration(self.handle, ptr(q), ptr(x), ptr(S)))
        return x, S

    def frame_jacobian3(self, q: ArrayLike, frame: str | int) -> NDArray[np.float64]:
        """(3, n) linear rows of the world-aligned Jacobian of a frame (name or Pinocchio id).

        Raises:
            FrameNotFoundError: for an unknown name or an id out of range, as
                :meth:`Robot.frame_jacobian` (the kernel checks the id too).

        """
        fid = self.robot.frame_id(frame)
        q = self._vec("q", q)
        out = np.empty((3, self.n))
        check(self._lib.clic_robot_frame_jacobian3(self.handle, ptr(q), fid, ptr(out)))
        return out

    def forward_dynamics(self, q: ArrayLike, dq: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """Acceleration ddq of M ddq + C dq + g + F = tau, as :meth:`Robot.forward_dynamics`."""
        q, dq, tau = self._vec("q", q), self._vec("dq", dq), self._vec("tau", tau)
        out = np.empty(self.n)
        check(self._lib.clic_robot_forward_dynamics(self.handle, ptr(q), ptr(dq), ptr(tau),
                                                    ptr(out)))
        return out
