"""The CLIC controller with its tick compiled: same constructor, same law, one C++ call per tick.

:class:`NativeCLIC` is a :class:`~clic.controllers.clic.CLIC`: the constructor validates the
gains and computes every constant in Python (reference-generator exponentials, filter weights,
window length, parametrisation); ``step`` then hands the measured state and the desired motion
to the kernel, which does the regressors, the filtered regressor, the window, T_e and the
parameter update exactly as the Python class does (``tests/test_native.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers.clic import CLIC
from ..impedance import ImpedanceModel
from ..model import Robot
from ..regressor import Parametrisation
from ..trajectory import Trajectory
from .robot import NativeRobot, check, ptr

__all__ = ["NativeCLIC"]


class NativeCLIC(CLIC):
    """:class:`~clic.controllers.clic.CLIC` with a compiled tick (same arguments).

    Raises:
        NativeUnavailableError: if the kernel cannot be compiled or loaded here.

    """

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None, **gains: object) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0,
                         **gains)  # type: ignore[arg-type]
        self._stepped = False
        self.native_robot = nr = NativeRobot(robot)
        lib = self._lib = nr._lib
        n, p = robot.n, self.p
        f = self._lp_Z
        ref = self.reference
        c = np.ascontiguousarray
        self._const = consts = dict(
            T=c(self.par.T, dtype=float), k2=c(np.broadcast_to(self.k2, (n,)), dtype=float),
            Phi=c(ref.Phi), G0=c(ref.G0), G1=c(ref.G1), md=c(impedance.md, dtype=float),
            bd=c(impedance.bd, dtype=float), kd=c(impedance.kd, dtype=float),
            filt=np.array([f.decay, f.b_zoh, f.b0, f.b1]), theta0=c(self.theta_hat0))
        ex = self.excitation
        h = lib.clic_ctrl_new(
            nr.handle, p, ptr(consts["T"]), self.k1, ptr(consts["k2"]), self.gamma, self.k_p,
            self.eps, self.alpha, self.rho, int(self.encourage), int(self.te_rule == "max"),
            ex.stride, ex.window.m, self.dt, ptr(consts["Phi"]), ptr(consts["G0"]),
            ptr(consts["G1"]), ptr(consts["md"]), ptr(consts["bd"]), ptr(consts["kd"]),
            ptr(consts["filt"]), ptr(consts["theta0"]))
        if not h:
            raise RuntimeError(f"native kernel: {lib.clic_last_error().decode()}")
        self.handle = h
        self._in = np.empty(6 * n)
        self._u = np.empty(n)
        self._tel = np.empty(4 * n + 2 * p + 2)
        self._in_p, self._u_p, self._tel_p = ptr(self._in), ptr(self._u), ptr(self._tel)

    def __del__(self) -> None:
        h = getattr(self, "handle", None)
        if h:
            self._lib.clic_ctrl_free(h)
            self.handle = None

    # read lazily from the kernel: a tick only copies the state in and the torque out
    @property
    def T_e(self) -> float | None:
        """[s] the excitation instant found so far (None before it)."""
        if not self._stepped:
            return None
        T_e = float(self._tel[-1])
        return None if np.isnan(T_e) else T_e

    @property
    def telemetry(self) -> dict[str, NDArray]:  # type: ignore[override]
        """The last tick's internals (q_r, dq_r, theta_hat before the update, e2, beta, e_p, ...)."""
        return telemetry_of(self._tel, self.robot.n, self.p) if self._stepped else {}

    @telemetry.setter
    def telemetry(self, value: dict) -> None:
        pass  # set by the base class's constructor; the kernel holds the real one

    @property
    def theta_hat(self) -> NDArray[np.float64]:  # type: ignore[override]
        """The current estimate (after the last update)."""
        if not self._stepped:
            return self.theta_hat0.copy()
        out = np.empty(self.p)
        self._lib.clic_ctrl_theta(self.handle, ptr(out))
        return out

    @theta_hat.setter
    def theta_hat(self, value: NDArray) -> None:
        pass  # the base class's constructor sets theta_hat0; reset() restarts from it

    def _pack(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        q, dq, tau_e = self.measured(q, dq, tau_e)
        self.desired = d = self.trajectory(t)
        np.concatenate((q, dq, tau_e, d.q, d.dq, d.ddq), out=self._in)

    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Start at t with q_r = q, dq_r = dq and all filters at rest."""
        self._pack(t, q, dq, tau_e)
        check(self._lib.clic_ctrl_reset(self.handle, t, self._in_p))
        self._stepped = False

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Torque for the period starting at t, then the parameter update (compiled)."""
        self._pack(t, q, dq, tau_e)
        check(self._lib.clic_ctrl_step(self.handle, t, self._in_p, self._u_p, self._tel_p))
        self._stepped = True
        return self._u.copy()


def telemetry_of(tel: NDArray, n: int, p: int) -> dict[str, NDArray]:
    """Split the kernel's telemetry row(s) (..., 4n + 2p + 2) into the logged series."""
    cut = np.cumsum([n, n, p, n, n, p, 1])
    q_r, dq_r, theta, e2, beta, e_p, lam = np.split(tel[..., :cut[-1]], cut[:-1], axis=-1)
    return {"q_r": q_r, "dq_r": dq_r, "theta_hat": theta, "e2": e2, "beta": beta, "e_p": e_p,
            "lambda_min": lam[..., 0]}
