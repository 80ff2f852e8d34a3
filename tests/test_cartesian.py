"""The Cartesian target impedance: its damping design, passivity, the joint reference it gives
(equal to the joint-space integration of the same target where J is square), and the Panda's
contact task with realism on (docs/design.md section 4c)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.integrate

from clic import load_robot
from clic.control.cartesian import (
    CartesianImpedance,
    CartesianReference,
    TaskError,
    cartesian_target,
    critical_damping,
    damped_inverse,
    lag_damping,
)
from clic.control.trajectory import Desired
from clic.errors import InvalidArgumentError, InvalidGainError, ShapeError
from clic.native import available
from clic.scenarios import get
from clic.sim.contact import contact_metrics
from clic.sim.run import run
from clic.sim.scenario import with_realism
from tolerances import EXACT

#: the five-bar's Cartesian reference against solve_ivp (rtol 1e-12) of the same target in
#: joint coordinates: the force is linear between ticks, so the only error is the ODE solver's
#: and the reference's Gauss-Newton stop (IK_TOL)
ODE = 1e-9
#: a double root of the characteristic polynomial moves by ~sqrt(eps) under rounding
DOUBLE_ROOT = 1e-6
#: |x(q_r) - x_r| the reference keeps on a redundant arm (Gauss-Newton per tick)
TASK_RESIDUAL = 1e-9

#: the compiled Cartesian reference against the Python one over 0.3 s of contact: the same
#: arithmetic in another order (measured 1e-16 rad ideal); with noise and a delay the stiff
#: contact amplifies rounding (measured 2e-9 rad in 0.5 s)
PARITY_IDEAL, PARITY_REAL = 1e-12, 1e-8

FIVE_BAR_HOME = np.array([0.0, 1.0])


def _spd(rng: np.random.Generator, m: int, scale: float) -> np.ndarray:
    A = rng.normal(size=(m, m))
    return scale * (A @ A.T + m * np.eye(m))


def test_critical_damping_gives_every_mode_a_damping_ratio_of_one() -> None:
    rng = np.random.default_rng(3)
    for m in (1, 2, 3, 6):
        Md, Kd = _spd(rng, m, 0.5), _spd(rng, m, 100.0)
        Bd = critical_damping(Md, Kd)
        omega = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(Md, Kd)).real))
        A = np.block([[np.zeros((m, m)), np.eye(m)],
                      [-np.linalg.solve(Md, Kd), -np.linalg.solve(Md, Bd)]])
        poles = np.sort(np.linalg.eigvals(A))
        assert np.abs(poles.imag).max() < DOUBLE_ROOT * omega.max()
        assert np.allclose(np.sort(-poles.real), np.repeat(omega, 2), rtol=DOUBLE_ROOT)
    # one axis: 2 zeta sqrt(m k); 2 sqrt(k) is critical only for a unit mass
    assert critical_damping([[4.0]], [[100.0]], zeta=0.7)[0, 0] == pytest.approx(2 * 0.7 * 20.0,
                                                                               rel=EXACT)
    assert critical_damping([[4.0]], [[100.0]])[0, 0] != pytest.approx(2 * np.sqrt(100.0))


def test_the_target_stores_no_energy_it_was_not_given() -> None:
    """Passivity: without input the stored energy 1/2 z'^T Md z' + 1/2 z^T Kd z never grows;
    with an input it grows by at most the work of f_e on z'."""
    rng = np.random.default_rng(5)
    Md, Kd = _spd(rng, 6, 0.2), _spd(rng, 6, 50.0)
    target = CartesianImpedance("tool", ("x", "y", "z", "rx", "ry", "rz"), Md,
                                critical_damping(Md, Kd, 0.3), Kd)
    ref = CartesianReference(load_robot("panda"), target, 1e-3)
    z = np.concatenate([rng.normal(size=6) * 0.1, rng.normal(size=6)])
    energy = [target.energy(z[:6], z[6:])]
    for _ in range(2000):
        z = ref.Phi @ z
        energy.append(target.energy(z[:6], z[6:]))
    assert np.all(np.diff(energy) <= EXACT * energy[0])
    assert energy[-1] < 1e-3 * energy[0]
    # with an input (f_e linear between samples), on a fine grid: V(t) - V(0) <= int z'^T f_e
    h = 1e-5
    fine = CartesianReference(load_robot("panda"), target, h)
    z, work, v0 = np.zeros(12), 0.0, 0.0
    f = lambda k: np.sin(np.arange(1, 7) * k * h * 3.0)  # noqa: E731
    for k in range(20000):
        zn = fine.Phi @ z + fine.G0 @ np.linalg.solve(Md, f(k)) \
            + fine.G1 @ np.linalg.solve(Md, f(k + 1) - f(k))
        work += 0.5 * h * (z[6:] @ f(k) + zn[6:] @ f(k + 1))
        z = zn
        assert target.energy(z[:6], z[6:]) - v0 <= work + 1e-9


def test_the_lag_damping_restores_the_damping_a_measurement_lag_takes() -> None:
    """Md s^2 + Bd s + Kd + k e^{-s lag}: with k lag added to Bd, the contact mode's damping
    is what it is without the lag (to first order in lag)."""
    md, bd, kd, k, lag = 2.0, 35.0, 150.0, 3e4, 2.3e-3
    extra = lag_damping(k, [0, 0, 2.0], lag, 3)
    assert np.allclose(extra, np.diag([0, 0, k * lag]), rtol=EXACT, atol=0)

    def damping(b: float, delay: float) -> float:
        """The rightmost real part of the contact's poles, the delay by its Pade(1) form."""
        poly = np.polyadd(np.polymul([md, b, kd], [delay / 2, 1]), np.polymul([k], [-delay / 2, 1]))
        return float(np.roots(poly).real.max())

    assert damping(bd, 0.0) < 0 < damping(bd, lag)  # the lag takes more than the target's ...
    assert damping(bd + k * lag, lag) == pytest.approx(damping(bd, 0.0), rel=0.25)  # ... back


def test_damped_inverse_is_the_inverse_away_from_singularities_and_bounded_at_them() -> None:
    rng = np.random.default_rng(1)
    J = rng.normal(size=(3, 7))
    Jp, lam2 = damped_inverse(J)
    assert lam2 == 0.0 and np.allclose(Jp, np.linalg.pinv(J), atol=EXACT)
    J[2] = J[1] * (1 + 1e-9)  # singular
    Jp, lam2 = damped_inverse(J)
    assert lam2 > 0 and np.isfinite(Jp).all() and np.abs(Jp).max() < 1e3


def _five_bar_run(force, ticks: int, dt: float = 1e-3):
    """The five-bar's Cartesian reference at P under a world force ``force(t)``, and the same
    target integrated in joint coordinates by solve_ivp."""
    robot = load_robot("five_bar")
    target = cartesian_target(robot, "P", FIVE_BAR_HOME, [300.0, 200.0])
    assert target.axes == ("x", "y")  # P's plane: J is square
    ref = CartesianReference(robot.create_state(), target, dt)
    q_d = FIVE_BAR_HOME + np.array([0.05, -0.03])
    d = Desired(q_d, np.zeros(2), np.zeros(2))
    kin = robot.create_state()

    def tau(t: float, q: np.ndarray) -> np.ndarray:
        return kin.frame_jacobian(q, "P")[:3].T @ force(t)

    ref.update(d, tau(0.0, FIVE_BAR_HOME), FIVE_BAR_HOME, np.zeros(2), True)
    rows = [(ref.q_r.copy(), ref.dq_r.copy(), ref.ddq_r.copy())]
    for k in range(1, ticks + 1):  # the measured q is the reference's (a perfect tracker)
        ref.update(d, tau(k * dt, ref.q_r), ref.q_r, ref.dq_r, False)
        rows.append((ref.q_r.copy(), ref.dq_r.copy(), ref.ddq_r.copy()))
    p_d = kin.frame_position(q_d, "P")[:2]

    def f(t: float, y: np.ndarray) -> np.ndarray:
        q, dq = y[:2], y[2:]
        J, b = kin.frame_jacobian(q, "P")[:2], kin.frame_bias(q, dq, "P")[:2]
        x = kin.frame_position(q, "P")[:2]
        a = np.linalg.solve(target.md, force(t)[:2] - target.bd @ (J @ dq)
                            - target.kd @ (x - p_d))
        return np.concatenate([dq, np.linalg.solve(J, a - b)])

    t = np.arange(ticks + 1) * dt
    sol = scipy.integrate.solve_ivp(f, (0, t[-1]), np.concatenate([FIVE_BAR_HOME, np.zeros(2)]),
                                    t_eval=t, rtol=1e-12, atol=1e-14, method="DOP853")
    ddq = np.array([f(tk, y)[2:] for tk, y in zip(t, sol.y.T, strict=True)])
    return robot, target, rows, sol.y.T, ddq, d


def test_five_bar_cartesian_reference_equals_the_joint_space_one() -> None:
    """Where J is square, q_r is the joint image of the Cartesian reference: the target
    integrated in joint coordinates (an independent algorithm: solve_ivp on
    J^T Md (J ddq + J' dq) + J^T Bd J dq + J^T Kd (x(q) - x_d) = J^T f_e)."""
    force = lambda t: np.array([2.0 + 3.0 * t, -1.0 + 0.5 * t, 0.0])  # noqa: E731  (linear: exact)
    _, _, rows, y, ddq, _ = _five_bar_run(force, 800)
    q_r = np.array([r[0] for r in rows])
    dq_r = np.array([r[1] for r in rows])
    ddq_r = np.array([r[2] for r in rows])
    assert np.abs(q_r - y[:, :2]).max() < ODE
    assert np.abs(dq_r - y[:, 2:]).max() < ODE
    assert np.abs(ddq_r - ddq).max() < 1e3 * ODE  # the acceleration: through J^-1 twice
    assert np.abs(q_r - FIVE_BAR_HOME).max() > 1e-3  # the force moved it


def test_task_error_is_zero_on_a_robot_that_follows_the_target() -> None:
    force = lambda t: np.array([1.0 + 2.0 * t, 0.5, 0.0])  # noqa: E731
    robot, target, rows, _, _, d = _five_bar_run(force, 300)
    err = TaskError(robot.create_state(), target)
    kin = robot.create_state()
    for k in (0, 150, 300):
        q, dq, ddq = rows[k]
        tau_e = kin.frame_jacobian(q, "P")[:3].T @ force(k * 1e-3)
        e = err.error(q, dq, ddq, d.q, d.dq, d.ddq, tau_e)
        assert np.abs(e).max() < 1e-6 * np.abs(tau_e).max()


def test_panda_pose_reference_stays_on_the_target_and_reads_a_force_exactly() -> None:
    sc = get("panda_surface")
    robot = sc.load_robot()
    target = sc.cartesian
    assert target.axes == ("x", "y", "z", "rx", "ry", "rz")
    ref = CartesianReference(robot.create_state(), target, 1e-3)
    q = sc.q0.copy()
    J = robot.frame_jacobian(q, sc.frame)
    f = np.array([0.3, -0.2, 5.0])
    assert np.allclose(ref.kin.force(q, J[:3].T @ f), np.concatenate([f, np.zeros(3)]),
                       atol=EXACT * 10)
    ref.update(sc.trajectory(0.0), J[:3].T @ f, q, np.zeros(robot.n), True)
    for k in range(1, 400):  # a constant push for 0.4 s, the desired motion's approach
        ref.update(sc.trajectory(k * 1e-3), J[:3].T @ f, ref.q_r, ref.dq_r, False)
        z, dz = ref.deviation
        d = ref.kin.task(*sc.trajectory(k * 1e-3))
        x_r = ref._reference_task(d, z, dz, np.zeros(6))
        assert np.abs(ref.kin.difference(x_r.p, x_r.R, ref.q_r)).max() < TASK_RESIDUAL
    assert np.linalg.norm(z[:3]) > 1e-3  # the push moved the reference


def test_bad_cartesian_targets_say_what_is_wrong() -> None:
    with pytest.raises(InvalidArgumentError, match="distinct names"):
        CartesianImpedance("P", ("x", "w"), 1.0, 1.0, 1.0)
    with pytest.raises(InvalidArgumentError, match="all three rotations"):
        CartesianImpedance("P", ("x", "rx"), 1.0, 1.0, 1.0)
    with pytest.raises(InvalidGainError, match="positive definite"):
        CartesianImpedance("P", ("x", "y"), [1.0, -1.0], 1.0, 1.0)
    with pytest.raises(InvalidGainError, match="symmetric"):
        CartesianImpedance("P", ("x", "y"), [[1.0, 0.5], [0.0, 1.0]], 1.0, 1.0)
    with pytest.raises(ShapeError, match="2 axes"):
        CartesianImpedance("P", ("x", "y"), np.eye(3), 1.0, 1.0)
    with pytest.raises(InvalidGainError, match="non-finite"):
        CartesianImpedance("P", ("x",), np.nan, 1.0, 1.0)
    robot = load_robot("five_bar")
    with pytest.raises(InvalidArgumentError, match="cannot move along"):
        cartesian_target(robot, "P", FIVE_BAR_HOME, 100.0, axes=("x", "z"))
    with pytest.raises(InvalidArgumentError, match="'position', 'pose'"):
        cartesian_target(robot, "P", FIVE_BAR_HOME, 100.0, axes="planar")
    target = cartesian_target(robot, "P", FIVE_BAR_HOME, 100.0, home=[0.0, 1.0, 2.0])
    with pytest.raises(ShapeError, match="home posture has 3 joints"):
        CartesianReference(robot, target, 1e-3)


def test_a_joint_space_controller_refuses_a_cartesian_scenario() -> None:
    with pytest.raises(InvalidArgumentError, match="joint-space target only.*clic_real"):
        run(get("panda_surface"), "smc", duration=0.01)


def _real(sc):
    """panda_surface with the issue's realism: noise x1, a 1-tick delay, libfranka's rate
    limit and the URDF torque limits."""
    return with_realism(sc, noise=1.0, delay=1, rate_limit=1000.0, torque_limit="urdf")


@pytest.mark.slow
def test_panda_surface_holds_its_contact_with_realism_on() -> None:
    sc = _real(get("panda_surface"))
    r = run(sc, "clic_real")
    c = contact_metrics(r, sc.force, sc.load_robot(), sc.cartesian, sc.trajectory, sc.frame)
    assert c["contact_losses"] == 0 and c["contact_fraction"] == 1.0
    assert c["force_error_ss"] <= 1.0
    assert c["held_from"] == pytest.approx(r.t[np.argmax(sc.force.penetration(r.p_frame) > 0)])


@pytest.mark.skipif(not available(), reason="the compiled kernel is not built here")
@pytest.mark.parametrize("world", ["ideal", "realism"])
def test_backends_agree_on_the_cartesian_contact(world: str) -> None:
    """The kernel's Cartesian reference (cartesian.cpp) in the compiled loop against the Python
    reference, through the first impact: to rounding in the ideal world; with noise, a delay and
    the rate limit, the contact's amplification of rounding stays below 1e-8 rad in 0.3 s."""
    sc = get("panda_surface")
    sc = dataclasses.replace(_real(sc) if world == "realism" else sc, duration=0.3)
    a, b = run(sc, "clic_real", backend="python"), run(sc, "clic_real", backend="native")
    assert b.params["backend"] == {"plant": "native", "controller": "native", "loop": "native"}
    tol = {"ideal": PARITY_IDEAL, "realism": PARITY_REAL}[world]
    for key in ("q", "q_r", "dq_r"):
        assert np.abs(a.series[key] - b.series[key]).max() < tol, key
    assert np.abs(a.series["e"] - b.series["e"]).max() < 1e3 * tol


@pytest.mark.skipif(not available(), reason="the compiled kernel is not built here")
def test_backends_agree_on_the_five_bar_cartesian_reference() -> None:
    """The same on a closed chain (the passive joints' bias in J' dq), P's 2-D target."""
    sc = get("five_bar_wall")
    target = cartesian_target(sc.load_robot(), "P", sc.q0, [300.0, 200.0])
    sc = dataclasses.replace(sc, cartesian=target, duration=0.2)
    a, b = run(sc, "clic", backend="python"), run(sc, "clic", backend="native")
    assert b.params["backend"]["loop"] == "native"
    for key in ("q", "q_r", "dq_r", "u"):
        assert np.abs(a.series[key] - b.series[key]).max() < PARITY_IDEAL, key
    assert np.abs(a.series["e"] - b.series["e"]).max() < 1e3 * PARITY_IDEAL  # the compiled e


def test_axes_given_out_of_order_keep_their_gains() -> None:
    """Md, Bd, Kd follow the axes they were given with, whatever the order."""
    a = CartesianImpedance("P", ("y", "x"), [1.0, 2.0], [3.0, 4.0], [100.0, 200.0])
    assert a.axes == ("x", "y")
    assert np.array_equal(np.diag(a.kd), [200.0, 100.0])
    assert np.array_equal(np.diag(a.md), [2.0, 1.0])
    robot = load_robot("five_bar")
    b = cartesian_target(robot, "P", FIVE_BAR_HOME, [200.0, 300.0], axes=("y", "x"))
    c = cartesian_target(robot, "P", FIVE_BAR_HOME, [200.0, 300.0], axes=("x", "y"))
    assert np.allclose(b.md, c.md, rtol=EXACT) and np.allclose(b.kd, c.kd, rtol=EXACT)
    with pytest.raises(InvalidArgumentError, match="distinct names"):
        cartesian_target(robot, "P", FIVE_BAR_HOME, 100.0, axes=("x", "w"))


def test_more_task_axes_than_joints_is_refused() -> None:
    target = CartesianImpedance("P", ("x", "y", "z"), 1.0, 1.0, 1.0)
    with pytest.raises(ShapeError, match="3 task axes.*2 joints"):
        CartesianReference(load_robot("five_bar"), target, 1e-3)


def _pose_start():
    """The Panda's pose target at a posture 0.18 rad off the desired, moving."""
    sc = get("panda_surface")
    robot = sc.load_robot()
    q = sc.q0 + np.array([0.1, -0.05, 0.1, 0.05, 0.1, -0.1, 0.1])
    dq = np.array([0.2, -0.1, 0.3, 0.1, -0.2, 0.3, 0.4])
    d = Desired(sc.q0, np.full(7, 0.1), np.full(7, -0.2))
    return sc, robot, q, dq, d


def test_the_reference_starts_at_the_robot_with_an_orientation_offset() -> None:
    sc, robot, q, dq, d = _pose_start()
    ref = CartesianReference(robot.create_state(), sc.cartesian, 1e-3)
    ref.update(d, np.zeros(7), q, dq, True)
    assert np.abs(ref.q_r - q).max() == 0.0
    assert np.abs(ref.dq_r - dq).max() < EXACT


def test_task_error_is_zero_on_the_target_with_an_orientation_offset() -> None:
    """A frame moving as the target's own reference (f_e = 0): e = 0 with the rotation too."""
    sc, robot, q, dq, d = _pose_start()
    ref = CartesianReference(robot.create_state(), sc.cartesian, 1e-3)
    ref.update(d, np.zeros(7), q, dq, True)
    err = TaskError(robot.create_state(), sc.cartesian)
    e = err.error(ref.q_r, ref.dq_r, ref.ddq_r, d.q, d.dq, d.ddq, np.zeros(7))
    assert np.abs(e).max() < 1e-8


@pytest.mark.skipif(not available(), reason="the compiled kernel is not built here")
@pytest.mark.parametrize("name", ["panda_surface", "five_bar"])
def test_the_compiled_task_error_is_the_python_one(name: str) -> None:
    """The compiled loop logs e through the kernel's TaskError (clic.sim.native_loop.error_rows):
    the same arithmetic in another order as TaskError.error, on random rows of states."""
    from clic.sim.native_loop import error_rows

    rng = np.random.default_rng(7)
    if name == "panda_surface":
        sc = get(name)
        robot, target, q0 = sc.load_robot(), sc.cartesian, sc.q0
    else:
        robot = load_robot("five_bar")
        target, q0 = cartesian_target(robot, "P", FIVE_BAR_HOME, [300.0, 200.0]), FIVE_BAR_HOME
    err = TaskError(robot.create_state(), target)
    n, rows = robot.n, 25
    q, qd = (q0 + 0.1 * rng.normal(size=(rows, n)) for _ in range(2))
    if name == "panda_surface":  # the stretched arm (q = 0) is singular: rows in the damped band
        q[:8] = 1e-3 * rng.normal(size=(8, n))
        lam2 = [damped_inverse(err.kin.jacobian(x))[1] for x in q]
        assert min(lam2[:8]) > 0.0 and max(lam2[8:]) == 0.0
    dq, ddq, dqd, ddqd, tau_e = (rng.normal(size=(rows, n)) for _ in range(5))
    a = err.error(q, dq, ddq, qd, dqd, ddqd, tau_e)
    compiled = error_rows(err, 1e-3)
    b = compiled(q, dq, ddq, qd, dqd, ddqd, tau_e)
    assert b.shape == (rows, n)
    assert np.abs(a - b).max() < EXACT * max(1.0, np.abs(a).max())
    with pytest.raises(ValueError, match=r"dq_d has shape \(25, 1\), expected \(25, 2\)|"
                                         r"dq_d has shape \(25, 1\), expected \(25, 7\)"):
        compiled(q, dq, ddq, qd, dqd[:, :1], ddqd, tau_e)
    joint = get("paper1").target()  # a joint target's error stays its own numpy arithmetic
    assert error_rows(joint, 1e-3) == joint.error
