"""Regressors: base parameters, the paper's parametrisation, momentum form behind Eq. (36)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import clic
from clic.model.paper import PAPER_THETA, paper_parametrisation
from conftest import paper_trajectory
from tolerances import EXACT, REGRESSOR_REL


def test_regressor_identity_five_bar(five_bar, paper, rng):
    for _ in range(100):
        q, dq, phi1, phi2 = rng.uniform(-2, 2, (4, 2))
        Y = five_bar.regressor(q, dq, phi1, phi2)
        ref = paper.mass_matrix(q) @ phi1 + paper.coriolis_matrix(q, dq) @ phi2 + paper.friction(dq)
        np.testing.assert_allclose(Y @ five_bar.theta, ref, atol=EXACT)
        ddq = phi1
        np.testing.assert_allclose(five_bar.regressor(q, dq, ddq, dq) @ five_bar.theta,
                                   five_bar.inverse_dynamics(q, dq, ddq), atol=EXACT)


def test_paper_parametrisation(five_bar, paper, rng):
    par = paper_parametrisation(five_bar)
    np.testing.assert_allclose(par.theta_true, PAPER_THETA, atol=1e-15)
    np.testing.assert_allclose(paper.theta, [1.06828125, 0.64125, 1.68, 0.6, 0.6], atol=1e-15)
    np.testing.assert_allclose(par.T @ PAPER_THETA, five_bar.theta, atol=EXACT)
    for _ in range(50):
        q, dq, phi1, phi2 = rng.uniform(-2, 2, (4, 2))
        Yp = five_bar.regressor(q, dq, phi1, phi2) @ par.T
        np.testing.assert_allclose(Yp, paper.regressor(q, dq, phi1, phi2), atol=EXACT)
        np.testing.assert_allclose(Yp @ PAPER_THETA, paper.regressor(q, dq, phi1, phi2) @ PAPER_THETA,
                                   atol=EXACT)


def test_five_bar_base_set_has_rank_six(five_bar):
    """4 inertial + 2 friction parameters.

    The paper's 3 inertial parameters (theta1, theta2, theta3) multiply phi1, phi1 cos(q2-q1)
    and phi2. A fourth combination, of the COM offsets across links 3 and 4 (mcy), multiplies
    sin(q2 - q1) phi and is identifiable but zero for this robot (the COMs lie on the link
    axes). kv1, kv2 complete the set.
    """
    assert five_bar.base.rank == 6
    friction = [k for k, n in enumerate(five_bar.base.names) if n.startswith("kv_")]
    assert len(friction) == 2
    mcy = [k for k, n in enumerate(five_bar.base.names) if "mcy" in n]
    assert len(mcy) == 1 and abs(five_bar.theta[mcy[0]]) < EXACT
    assert five_bar.base.sample_error < 1e-9


def test_momentum_and_remaining_regressors_match_eq_36(five_bar, paper, rng):
    T = paper_parametrisation(five_bar).T
    for _ in range(50):
        q, dq = rng.uniform(-2, 2, (2, 2))
        np.testing.assert_allclose(five_bar.momentum_regressor(q, dq) @ T,
                                   paper.momentum_regressor(q, dq), atol=EXACT)
        np.testing.assert_allclose(five_bar.remaining_regressor(q, dq) @ T,
                                   paper.remaining_regressor(q, dq), atol=EXACT)
        np.testing.assert_allclose(five_bar.momentum_regressor(q, dq) @ five_bar.theta,
                                   five_bar.mass_matrix(q) @ dq, atol=EXACT)


def test_momentum_form_reproduces_inverse_dynamics(five_bar):
    """d/dt(Y_p theta) + Y_o theta = inverse dynamics along the smooth trajectory (37).

    d/dt by a 4th-order central difference in time of the exact Y_p along the trajectory.
    """
    h = 1e-3
    for t in np.linspace(0.3, 17.7, 40):
        ts = t + h * np.array([-2, -1, 1, 2])
        Q, DQ, _ = paper_trajectory(ts)
        p = [five_bar.momentum_regressor(q, dq) @ five_bar.theta for q, dq in zip(Q, DQ, strict=True)]
        dp = (p[0] - 8 * p[1] + 8 * p[2] - p[3]) / (12 * h)
        (q,), (dq,), (ddq,) = paper_trajectory(np.array([t]))
        lhs = dp + five_bar.remaining_regressor(q, dq) @ five_bar.theta
        np.testing.assert_allclose(lhs, five_bar.inverse_dynamics(q, dq, ddq), atol=1e-9)


@pytest.mark.parametrize("name", ["panda", "ur5", "double_pendulum"])
def test_serial_robots_against_rnea_and_crba(name, rng):
    robot = clic.load_robot(name)
    n_friction = sum(1 for s in robot.base.names if s.startswith("kv_"))
    print(f"\n{name}: n={robot.n}, base parameters {robot.base.rank} "
          f"({robot.base.rank - n_friction} inertial + {n_friction} friction)")
    model, data = robot.model, robot.model.createData()
    for _ in range(40):
        q = rng.uniform(-1.5, 1.5, robot.n)
        dq, ddq, phi1, phi2 = rng.standard_normal((4, robot.n))
        tau = pin.rnea(model, data, q, dq, ddq) + robot.damping * dq
        Y = robot.regressor(q, dq, ddq, dq)
        np.testing.assert_allclose(Y @ robot.theta, tau, rtol=0,
                                   atol=REGRESSOR_REL * max(1.0, np.max(np.abs(tau))))
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(robot.mass_matrix(q), M, atol=EXACT)
        # the Christoffel C through the polarised regressor
        C = pin.computeCoriolisMatrix(model, data, q, dq)
        lhs = robot.regressor(q, dq, phi1, phi2) @ robot.theta
        g = pin.computeGeneralizedGravity(model, data, q)
        ref = M @ phi1 + C @ phi2 + g + robot.damping * dq
        np.testing.assert_allclose(lhs, ref, atol=REGRESSOR_REL * max(1.0, np.max(np.abs(ref))))
        Yp = robot.momentum_regressor(q, dq)
        np.testing.assert_allclose(Yp @ robot.theta, M @ dq, atol=EXACT * max(1.0, np.max(np.abs(M @ dq))))
        Yo = robot.remaining_regressor(q, dq)
        np.testing.assert_allclose(Yo @ robot.theta, -C.T @ dq + g + robot.damping * dq,
                                   atol=REGRESSOR_REL * max(1.0, np.max(np.abs(g))))


def test_double_pendulum_gravity_is_in_the_regressor():
    robot = clic.load_robot("double_pendulum")
    q = np.array([0.3, -0.5])
    zero = np.zeros(2)
    g = robot.regressor(q, zero, zero, zero) @ robot.theta
    assert np.max(np.abs(g)) > 0.01  # [N m]: gravity acts (the links are light)
    np.testing.assert_allclose(g, robot.gravity(q), atol=EXACT)
