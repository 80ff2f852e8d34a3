"""The five-bar from the URDF (open tree + loop closure) against the paper's closed form."""

from __future__ import annotations

import numpy as np

from clic.model.validation import constraint_dynamics
from conftest import paper_trajectory
from tolerances import CLOSURE, CONSTRAINT_DYNAMICS, EXACT, FINITE_DIFF


def _assert_parallelogram(robot, q):
    """Passive joints on the parallelogram branch: link4 at absolute q2, link3 at q1.

    Passive angles are reported in (-pi, pi] (one configuration per posture, whatever the path).
    """
    x = robot.full_configuration(q)
    names = [robot.model.names[j] for j in range(1, robot.model.njoints)]
    x_by = dict(zip(names, x, strict=True))
    for joint, expected in (("q4", q[1] - q[0]), ("q3", q[0] - q[1])):
        assert -np.pi < x_by[joint] <= np.pi
        np.testing.assert_allclose(np.sin(x_by[joint] - expected), 0.0, atol=EXACT)
        np.testing.assert_allclose(np.cos(x_by[joint] - expected), 1.0, atol=EXACT)


def test_structure(five_bar):
    assert five_bar.n == 2
    assert five_bar.joint_names == ["q1", "q2"]
    assert sorted(five_bar.passive_names) == ["q3", "q4"]
    assert [c.name for c in five_bar.doc.constraints] == ["closure_C"]
    np.testing.assert_allclose(five_bar.friction([0.1, 0.2], [1.0, 1.0]), [0.6, 0.6], atol=EXACT)


def test_random_states_match_closed_form(five_bar, paper, rng):
    for _ in range(120):
        q, dq = rng.uniform(-np.pi, np.pi, (2, 2))
        np.testing.assert_allclose(five_bar.mass_matrix(q), paper.mass_matrix(q), atol=EXACT)
        np.testing.assert_allclose(
            five_bar.coriolis_matrix(q, dq), paper.coriolis_matrix(q, dq), atol=EXACT)
        np.testing.assert_allclose(five_bar.friction(q, dq), paper.friction(dq), atol=EXACT)
        np.testing.assert_allclose(five_bar.gravity(q), paper.gravity(q), atol=EXACT)
        np.testing.assert_allclose(
            five_bar.frame_jacobian(q, "P")[:2], paper.jacobian(q), atol=EXACT)
        np.testing.assert_allclose(five_bar.frame_position(q, "P")[:2], paper.point(q), atol=EXACT)
        assert five_bar.closure_residual(q) < CLOSURE
        _assert_parallelogram(five_bar, q)


def test_paper_trajectory_through_flat_configuration(five_bar, paper):
    """18 s of (37) at 1 kHz: it crosses q1 = q2 (the flat, singular parallelogram) 4 times."""
    t = np.arange(18001) * 1e-3
    Q, DQ, _ = paper_trajectory(t)
    gap = np.abs(Q[:, 0] - Q[:, 1])
    assert np.sum(gap < 1e-12) >= 3, "the samples must hit q1 = q2 exactly"
    worst = np.zeros(5)
    for q, dq in zip(Q, DQ, strict=True):
        M, C = five_bar.mass_matrix(q), five_bar.coriolis_matrix(q, dq)
        J = five_bar.frame_jacobian(q, "P")
        assert np.all(np.isfinite(M)) and np.all(np.isfinite(C)) and np.all(np.isfinite(J))
        worst = np.maximum(worst, [
            np.max(np.abs(M - paper.mass_matrix(q))),
            np.max(np.abs(C - paper.coriolis_matrix(q, dq))),
            np.max(np.abs(five_bar.friction(q, dq) - paper.friction(dq))),
            np.max(np.abs(J[:2] - paper.jacobian(q))),
            five_bar.closure_residual(q),
        ])
        _assert_parallelogram(five_bar, q)
    print(f"\nmax errors along (37): M {worst[0]:.2e}  C {worst[1]:.2e}  F {worst[2]:.2e}  "
          f"J {worst[3]:.2e}  closure {worst[4]:.2e} m")
    assert np.all(worst[:4] < EXACT)
    assert worst[4] < CLOSURE


def test_exactly_flat_is_finite(five_bar, paper):
    q = np.array([0.37, 0.37])
    for f in (five_bar.mass_matrix, five_bar.tangent_map, five_bar.gravity):
        assert np.all(np.isfinite(f(q)))
    dq = np.array([0.3, -0.8])
    C = five_bar.coriolis_matrix(q, dq)
    np.testing.assert_allclose(C, paper.coriolis_matrix(q, dq), atol=EXACT)
    ddq = five_bar.forward_dynamics(q, dq, np.array([1.0, -2.0]))
    np.testing.assert_allclose(ddq, paper.forward_dynamics(q, dq, [1.0, -2.0]), atol=EXACT)
    np.testing.assert_allclose(five_bar.tangent_map(q), [[1, 0], [-1, 1], [0, 1], [1, -1]],
                               atol=EXACT)


def test_mdot_minus_2c_is_skew(five_bar, rng):
    h = 1e-5
    for _ in range(30):
        q, dq = rng.uniform(-2, 2, (2, 2))
        Mdot = (five_bar.mass_matrix(q + h * dq) - five_bar.mass_matrix(q - h * dq)) / (2 * h)
        N = Mdot - 2 * five_bar.coriolis_matrix(q, dq)
        np.testing.assert_allclose(N + N.T, 0.0, atol=FINITE_DIFF)


def test_forward_dynamics_against_pinocchio_constraint_dynamics(five_bar, rng):
    """Independent algorithm: proximal KKT solve of the full tree with the closure."""
    for _ in range(30):
        q, dq, tau = rng.uniform(-2, 2, (3, 2))
        ddq = five_bar.forward_dynamics(q, dq, tau)
        np.testing.assert_allclose(constraint_dynamics(five_bar, q, dq, tau), ddq,
                                   atol=CONSTRAINT_DYNAMICS)
        np.testing.assert_allclose(five_bar.inverse_dynamics(q, dq, ddq), tau, atol=EXACT)


def test_energy_balance_of_free_motion(five_bar):
    """Physical property: with friction, kinetic energy decays at the rate -dq^T D dq."""
    q, dq = np.array([0.4, -0.3]), np.array([1.0, 0.5])
    dt, steps = 1e-3, 200
    energy = [0.5 * dq @ five_bar.mass_matrix(q) @ dq]
    dissipated = 0.0
    for _ in range(steps):
        def f(state):
            qq, vv = state[:2], state[2:]
            return np.concatenate([vv, five_bar.forward_dynamics(qq, vv, np.zeros(2))])
        s = np.concatenate([q, dq])
        k1 = f(s)
        k2 = f(s + dt / 2 * k1)
        k3 = f(s + dt / 2 * k2)
        k4 = f(s + dt * k3)
        p_now = 0.6 * dq @ dq
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, dq = s[:2], s[2:]
        dissipated += dt / 2 * (p_now + 0.6 * dq @ dq)
        energy.append(0.5 * dq @ five_bar.mass_matrix(q) @ dq)
    np.testing.assert_allclose(energy[0] - energy[-1], dissipated, rtol=1e-5)
