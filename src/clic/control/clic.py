"""The composite-learning impedance controller (CLIC) of the seed paper.

Control law, Eq. (12) with the errata of docs/design.md section 4::

    u = k2 e2 + Y(ddq_r + k1 de1, dq_r + k1 e1, q, dq) theta_hat - beta(e2, tau_e)

with e1 = q_r - q, e2 = de1 + k1 e1 (10); the interaction term, Eq. (13)::

    beta = [1 - tanh(e2^T tau_e / eps)] tau_e   if e2^T tau_e >= 0,   tau_e otherwise

Under sensor noise the sign of e2^T tau_e is the noise's wherever CLIC tracks well (e2 ~ 0), and
beta switches tau_e in and out at the sample rate (max |e| 0.017 -> 5.1 N m on Case 1 with the
typical noise). With ``beta_filter`` the decision reads s = LP[e2]^T LP[tau_e] (first-order
filters of that bandwidth); with ``beta_deadzone`` = kappa it encourages only where s exceeds
kappa times the noise of s, measured online (:meth:`CLIC.interaction`, docs/design.md section 4).

and the composite-learning law, Eq. (21)::

    theta_hat' = gamma (Y^T e2 + k_p e_p),   e_p = N_e - Q_e theta_hat   (0 before T_e)

integrated once per period, the stiff composite part implicitly (see ``CLIC._update``).

The filtered regressor W = phi * Y(ddq, dq, q, dq) of Eq. (17) is built without accelerations
for any robot: W = alpha s/(s+alpha)[Y_p] + alpha/(s+alpha)[Y_o] = alpha Y_p + LP[Y_o - alpha Y_p],
with Y_p the momentum regressor and Y_o the remaining one (docs/design.md section 3). y = LP[u + tau_e]
uses the held torque exactly (ZOH) and the sampled tau_e with a first-order hold. The held torque
is the command u (the paper's), or with ``learn_from="applied"`` the torque that acted: what the
drives applied of u after their torque and rate limits (reported by :meth:`CLIC.torque_applied`;
on a robot, its measured joint torque), so that y = W theta holds when the drives saturate.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ..errors import InvalidGainError, UnknownNameError
from ..model.regressor import Parametrisation
from ..model.state import Robot
from ..util.arguments import as_vector, positive, positive_gain
from .base import ImpedanceController
from .cartesian import CartesianImpedance, CartesianReference
from .excitation import TE_RULES, Excitation
from .filters import FirstOrder
from .impedance import ImpedanceModel
from .trajectory import Trajectory

__all__ = ["BETA_FILTER", "BETA_DEADZONE", "CLIC", "CLICGains", "CLICLoopGains", "LEARN_FROM",
           "NOISE_TIME", "beta", "clic_gains", "noise_deadzone"]

#: [rad/s] bandwidth of the filters on e2 and tau_e that beta's decision reads (clic_real):
#: 20 Hz, a fifth of the typical velocity filter (100 Hz). Chosen from a measured table (docs/
#: studies/README.md: 5, 10, 20 Hz x kappa 2, 3): 5 Hz lags the wall's contact transients (+11 %
#: force error without noise), 20 Hz keeps Case 1's figures (0.0156 ideal, 0.14 noise x1)
BETA_FILTER = 2.0 * np.pi * 20.0
#: the dead zone of beta's decision in standard deviations of the noise of the filtered s
BETA_DEADZONE = 3.0
#: [s] time constant of the running estimate of the noise of s = e2^T tau_e
NOISE_TIME = 1.0

#: what the filtered torque y = LP[tau + tau_e] is built from (CLICGains.learn_from)
LEARN_FROM = ("command", "applied")


def beta(e2: NDArray[np.float64], tau_e: NDArray[np.float64], eps: float) -> NDArray[np.float64]:
    """Interaction term of Eq. (13): encourages (-> 0) or suppresses (= tau_e) the motion.

    Continuous at e2^T tau_e = 0, where both branches give tau_e.
    """
    s = float(e2 @ tau_e)
    return (1.0 - np.tanh(s / eps)) * tau_e if s >= 0.0 else tau_e.copy()


def noise_deadzone(variance: float, decay: float, kappa: float) -> float:
    """Kappa x the standard deviation of a first-order filter's output, given its input's.

    ``variance``: of the unfiltered s about the filtered one (white, to first order);
    ``decay``: the filter's a = exp(-omega dt), which passes (1 - a) / (1 + a) of a white
    noise's variance.
    """
    return kappa * float(np.sqrt(variance * (1.0 - decay) / (1.0 + decay)))


@dataclass(frozen=True)
class CLICGains:
    """The gains of CLIC, checked once: what the Python and the compiled controller both take.

    Attributes:
        k1: [1/s] gain of e2 = de1 + k1 e1.
        k2: [N m s/rad] feedback gain, one per joint (a scalar is broadcast by :meth:`checked`).
        gamma: learning rate.
        k_p: weight of the prediction error (0: composite-free adaptation).
        eps: [N m rad/s] width of the transition zone of beta.
        alpha: [1/s] bandwidth of the filter (15).
        tau_d: [s] excitation window.
        rho: interval-excitation threshold on lambda_min(Q) (Definition 1). Not given by the
            paper: it is the guaranteed rate gamma k_p rho of the parameter convergence.
        encourage: use beta of (13); False gives beta = tau_e (the paper's Figs 3, 6).
        te_rule: ``"first"`` (paper) or ``"max"``, see :mod:`clic.control.excitation`.
        rate: [1/s] None (the paper) or the decay rate asked of the parameter error: at T_e,
            k_p becomes rate / (gamma lambda_min(Q_e)), so that the slowest mode of the
            composite term, theta~' = -gamma k_p Q_e theta~, decays at ``rate`` on any robot
            whatever its excitation (the paper's k_p = 4 gives gamma k_p lambda_min from ~1e-5/s
            on an arm); see :meth:`composite_weight` and docs/design.md section 4b.
        relearn: None (the paper: Q_e, N_e frozen for ever at T_e) or the threshold of the
            re-learning rule on the relative residual ||N(t) - Q(t) theta_e|| / ||N(t)|| of the
            frozen estimate theta_e = Q_e^-1 N_e against the current window: above it the
            plant has changed, and the window is re-armed (T_e searched anew on data after
            the detection), :class:`~clic.control.excitation.Excitation`, docs/design.md section 7.
        learn_from: ``"command"`` (the paper: y = LP[u + tau_e] with the commanded u) or
            ``"applied"`` (the torque that acted, as the drives report it through
            :meth:`CLIC.torque_applied`; the command where none is reported).
        beta_filter: [rad/s] None (the paper: beta decides on e2^T tau_e) or the bandwidth of
            first-order filters on e2 and tau_e whose product beta decides on.
        beta_deadzone: None (no dead zone) or kappa: beta encourages only where the filtered
            s exceeds kappa standard deviations of its noise, estimated online over NOISE_TIME
            from s minus the filtered s (needs ``beta_filter``).

    """

    k1: float = 1.0
    k2: ArrayLike = 2.0
    gamma: float = 2.0
    k_p: float = 4.0
    eps: float = 0.01
    alpha: float = 1.0
    tau_d: float = 4.0
    rho: float = 0.01
    encourage: bool = True
    te_rule: str = "first"
    rate: float | None = None
    relearn: float | None = None
    learn_from: str = "command"
    beta_filter: float | None = None
    beta_deadzone: float | None = None

    def composite_weight(self, lambda_e: float) -> float:
        """k_p in force once T_e is found with lambda_min(Q_e) = ``lambda_e``.

        The rule for ``rate``: gamma k_p lambda_e = rate. The faster modes decay at rate
        lambda_i / lambda_e; the update integrates the composite term implicitly (backward
        Euler), which is stable for any gamma k_p lambda_max(Q_e) at any sample rate.
        (A normalised term, rate (Q_e^-1 N_e - theta_hat), was tried: every mode at ``rate``
        is then too weak beside the tracking term gamma Y^T e2, and the double pendulum's
        parameter error grew to 37 % at 10 s.)
        """
        if self.rate is None or self.k_p == 0.0:
            return self.k_p
        return self.rate / (self.gamma * lambda_e)

    def checked(self, n: int) -> CLICGains:
        """The same gains validated for n joints (k2 as a read-only vector of n entries).

        Raises:
            InvalidGainError: for a gain out of its range or an unknown T_e rule.

        """
        if self.te_rule not in TE_RULES:
            raise UnknownNameError(f"te_rule={self.te_rule!r}: use one of {', '.join(TE_RULES)}")
        if self.learn_from not in LEARN_FROM:
            raise UnknownNameError(f"learn_from={self.learn_from!r}: use one of "
                                   f"{', '.join(LEARN_FROM)}")
        if self.beta_deadzone is not None and self.beta_filter is None:
            raise InvalidGainError("beta_deadzone needs beta_filter: the dead zone is set from "
                                   "the noise of the filtered e2^T tau_e (give beta_filter, "
                                   f"e.g. {BETA_FILTER:.4g} rad/s)")
        k2 = positive_gain("k2", self.k2, n)
        k2.setflags(write=False)
        return replace(self, k1=positive("k1", self.k1), k2=k2, gamma=positive("gamma", self.gamma),
                       k_p=positive("k_p", self.k_p, allow_zero=True), eps=positive("eps", self.eps),
                       alpha=positive("alpha", self.alpha), tau_d=positive("tau_d", self.tau_d),
                       rho=positive("rho", self.rho), encourage=bool(self.encourage),
                       rate=None if self.rate is None else positive("rate", self.rate),
                       relearn=None if self.relearn is None else positive("relearn", self.relearn),
                       beta_filter=None if self.beta_filter is None
                       else positive("beta_filter", self.beta_filter),
                       beta_deadzone=None if self.beta_deadzone is None
                       else positive("beta_deadzone", self.beta_deadzone, allow_zero=True))

    @property
    def name(self) -> str:
        """``clic``, ``clic_no_beta`` (no encouragement term) or ``clic_kp0`` (k_p = 0)."""
        if not self.encourage:
            return "clic_no_beta"
        return "clic_kp0" if self.k_p == 0.0 else "clic"


_GAIN_NAMES = frozenset(f.name for f in fields(CLICGains))


def clic_gains(n: int, gains: CLICGains | None, overrides: dict[str, object]) -> CLICGains:
    """``gains`` (default :class:`CLICGains`) with keyword ``overrides``, checked for n joints.

    Raises:
        InvalidGainError: for an unknown gain name or a gain out of its range.

    """
    base = gains or CLICGains()
    unknown = sorted(set(overrides) - _GAIN_NAMES)
    if unknown:
        raise UnknownNameError(f"unknown CLIC gains {unknown}; the gains are "
                               f"{', '.join(f.name for f in fields(CLICGains))}")
    return replace(base, **overrides).checked(n)  # type: ignore[arg-type]


class CLICLoopGains:
    """What the diagnosis reads of a CLIC's gains (the Python CLIC's and the compiled one's)."""

    gains: CLICGains

    def feedback_gain(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """k2: u = k2 e2 + ..., e2 = de1 + k1 e1."""
        return np.asarray(self.gains.k2, dtype=float)

    @property
    def learning_rate(self) -> float:
        """Gamma of Eq. (21)."""
        return float(self.gains.gamma)


class CLIC(CLICLoopGains, ImpedanceController):
    """Composite-learning impedance control, Eqs. (12), (13), (21).

    Args:
        robot, impedance, trajectory, dt, parametrisation, theta_hat0: see
            :class:`~clic.control.base.ImpedanceSetup`.
        gains: the :class:`CLICGains` (default: the paper's); keyword arguments (``gamma=...``)
            override single gains.
        cartesian: a :class:`~clic.control.cartesian.CartesianImpedance` the reference q_r
            comes from (:class:`~clic.control.cartesian.CartesianReference`) instead of the
            joint target ``impedance`` (None).

    Attributes:
        gains: the checked :class:`CLICGains`.

    """

    def __init__(self, robot: Robot, impedance: ImpedanceModel, trajectory: Trajectory, dt: float,
                 parametrisation: Parametrisation | None = None,
                 theta_hat0: ArrayLike | None = None, gains: CLICGains | None = None,
                 cartesian: CartesianImpedance | None = None, **overrides: object) -> None:
        super().__init__(robot, impedance, trajectory, dt, parametrisation, theta_hat0)
        self.gains = g = clic_gains(robot.n, gains, overrides)
        self.name = g.name
        #: the Cartesian target q_r comes from (None: the joint target ``impedance``)
        self.cartesian = cartesian
        if cartesian is not None:
            self.reference = CartesianReference(robot.create_state(), cartesian, dt)
        n, p = robot.n, self.p
        self._lp_Z = FirstOrder(g.alpha, dt, (n, p))
        self._lp_y = FirstOrder(g.alpha, dt, (n,))
        self.excitation = Excitation(n, p, dt, g.tau_d, g.rho, g.te_rule, relearn=g.relearn)
        # interaction's filter decay and noise-average weight, fixed with the gains and dt
        self._beta_a = 0.0 if g.beta_filter is None else float(np.exp(-g.beta_filter * dt))
        self._noise_w = 1.0 - float(np.exp(-dt / NOISE_TIME))

    @property
    def T_e(self) -> float | None:
        """[s] the excitation instant found so far (None before it)."""
        return self.excitation.T_e

    @property
    def relearn_residual(self) -> float:
        """The re-learning rule's last relative residual r (0 before it is first computed)."""
        return self.excitation.residual

    @property
    def rearm_times(self) -> list[float]:
        """[s] the instants the re-learning rule re-armed the excitation window."""
        return list(self.excitation.rearms)

    def _regressors_for_W(self, q: NDArray, dq: NDArray) -> tuple[NDArray, NDArray]:
        T = self.par.T
        Yp = self.robot.momentum_regressor(q, dq) @ T
        Yo = self.robot.remaining_regressor(q, dq) @ T
        return Yp, Yo - self.gains.alpha * Yp

    def reset(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        """Start at t with q_r = q, dq_r = dq and all filters at rest (W(t) = 0, y(t) = 0)."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        self.theta_hat = self.theta_hat0.copy()
        self._reference(t, tau_e, True, q, dq)
        g = self.gains
        self.excitation = Excitation(self.robot.n, self.p, self.dt, g.tau_d, g.rho, g.te_rule,
                                     relearn=g.relearn)
        Yp, Z = self._regressors_for_W(q, dq)
        self._lp_Z.x = -self.gains.alpha * Yp  # phi * d/dt(Y_p) starts from zero with Y_p(0) != 0
        self._lp_y.x = np.zeros(self.robot.n)
        self._Z, self._tau_e, self._u = Z, tau_e.copy(), None
        self._lu_key: float | None = None
        self._beta_state: tuple[NDArray, NDArray, float] | None = None  # LP e2, LP tau_e, var

    def _filters(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> None:
        Yp, Z = self._regressors_for_W(q, dq)
        if self._u is not None:  # advance from the previous tick to this one
            self._lp_Z.foh(self._Z, Z)
            self._lp_y.zoh(self._u)
            self._lp_y.x += self._lp_y.b0 * self._tau_e + self._lp_y.b1 * tau_e
        self._Z, self._tau_e = Z, tau_e.copy()
        W = self.gains.alpha * Yp + self._lp_Z.x
        armed = len(self.excitation.rearms)
        self.excitation.push(t, W, self._lp_y.x)
        if len(self.excitation.rearms) != armed:
            # re-armed: the filters restart at rest, so that y = W theta holds for the new
            # plant from now on (their memory of the old one decays only at rate alpha)
            self._lp_Z.x = -self.gains.alpha * Yp
            self._lp_y.x = np.zeros(self.robot.n)

    def interaction(self, e2: NDArray[np.float64], tau_e: NDArray[np.float64]) -> NDArray[np.float64]:
        """Beta of this tick: Eq. (13), or decided on filtered signals outside a noise dead zone.

        With ``beta_filter`` (omega) the filters LP[e2], LP[tau_e] start at the first tick's
        values and advance by x <- a x + (1 - a) input, a = exp(-omega dt); s is their product,
        and the variance of e2^T tau_e - s is averaged with weight 1 - exp(-dt / NOISE_TIME).
        With ``beta_deadzone`` kappa, beta = (1 - tanh((s - d) / eps)) tau_e where s > d =
        kappa sigma (:func:`noise_deadzone`), and tau_e (no encouragement) otherwise.
        """
        g = self.gains
        if not g.encourage:
            return tau_e
        if g.beta_filter is None:
            return beta(e2, tau_e, g.eps)
        a = self._beta_a
        if self._beta_state is None:
            ef, tf, var = e2.copy(), tau_e.copy(), 0.0
        else:
            ef, tf, var = self._beta_state
            ef = a * ef + (1.0 - a) * e2
            tf = a * tf + (1.0 - a) * tau_e
        s = float(ef @ tf)
        w = self._noise_w
        var = (1.0 - w) * var + w * (float(e2 @ tau_e) - s) ** 2
        self._beta_state = (ef, tf, var)
        x = s - (noise_deadzone(var, a, g.beta_deadzone) if g.beta_deadzone is not None else 0.0)
        return (1.0 - np.tanh(x / g.eps)) * tau_e if x >= 0.0 else tau_e.copy()

    def torque_applied(self, u: ArrayLike) -> None:
        """The torque that acts over the period just commanded (the drives' output).

        With ``learn_from="applied"`` the filtered torque y integrates it instead of the
        command (module docstring); call it after each :meth:`step`. Otherwise it is ignored.

        Raises:
            ShapeError, NonFiniteError: for a torque not of n finite values.

        """
        if self.gains.learn_from == "applied" and self._u is not None:
            self._u = as_vector("u", u, self.robot.n).copy()

    def step(self, t: float, q: NDArray, dq: NDArray, tau_e: NDArray) -> NDArray[np.float64]:
        """Torque for the period starting at t, then the parameter update, Eqs. (12), (21)."""
        q, dq, tau_e = self.measured(q, dq, tau_e)
        if self._u is not None:
            self._reference(t, tau_e, False, q, dq)
        ref = self.reference
        e1, de1 = ref.q_r - q, ref.dq_r - dq
        e2 = de1 + self.gains.k1 * e1
        Y = self.Y(q, dq, ref.ddq_r + self.gains.k1 * de1, dq + e2)
        b = self.interaction(e2, tau_e)
        u = self.gains.k2 * e2 + Y @ self.theta_hat - b
        self._filters(t, q, dq, tau_e)
        ex = self.excitation
        e_p = ex.prediction_error(self.theta_hat)
        self._log(q, dq, e2=e2, beta=b.copy(), e_p=e_p, lambda_min=ex.lambda_min,
                  rearms=float(len(ex.rearms)))
        self.theta_hat = self._update(Y.T @ e2)
        self._u = u
        return u

    def _update(self, grad: NDArray[np.float64]) -> NDArray[np.float64]:
        """One period of Eq. (21), the composite part -gamma k_p Q_e theta_hat implicitly.

        Backward Euler on the stiff linear term, (I + dt gamma k_p Q_e) theta+ =
        theta + dt gamma (Y^T e2 + k_p N_e), is stable for any lambda_max(Q_e) (explicit Euler
        needs dt gamma k_p lambda_max < 2, which a heavy arm's window breaks); its LU factors
        are computed once per Q_e.
        """
        ex, step = self.excitation, self.dt * self.gains.gamma
        if ex.T_e is None or self.gains.k_p == 0.0:
            return self.theta_hat + step * grad
        k_p = self.gains.composite_weight(ex.lambda_e)
        if self._lu_key != ex.T_e:
            self._lu = scipy.linalg.lu_factor(np.eye(self.p) + step * k_p * ex.Q_e)
            self._lu_key = ex.T_e
        return scipy.linalg.lu_solve(self._lu, self.theta_hat + step * (grad + k_p * ex.N_e))
