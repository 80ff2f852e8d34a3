"""The closed-chain model is a function of the state alone (docs/design.md section 2).

The same (q, dq) must give the same S, M, C and regressors whatever was queried before: states
are evaluated in forward, reverse and shuffled order on fresh states of one model, on both
backends, and compared. Wherever the passive closure Jacobian is well conditioned they agree to
HISTORY_TOL; towards the edge of a workspace (condition number kappa -> inf) the quantities are
themselves only known to about NOISE_ULPS eps kappa^2, and that is the bound there.
"""

from __future__ import annotations

import numpy as np
import pytest

from clic.errors import AssemblyError
from clic.model.closure import NOISE_ULPS
from clic.model.description import load_robot
from clic.model.native_robot import NativeRobot
from clic.model.validation import HISTORY_TOL, random_states
from conftest import paper_trajectory

MECHANISMS = ["five_bar", "five_bar_nonparallel", "five_bar_heavy", "four_bar"]
EPS = float(np.finfo(float).eps)
_ROBOTS: dict[str, object] = {}


def _robot(name: str):
    if name not in _ROBOTS:
        _ROBOTS[name] = load_robot(name)
    return _ROBOTS[name]


def _evaluator(robot, backend: str):
    """A fresh state of ``robot`` on ``backend`` and what it gives at one state."""
    if backend == "python":
        state = robot.create_state()

        def values(q, dq, phi1, phi2):
            return [state.tangent_map(q), state.mass_matrix(q), state.coriolis_matrix(q, dq),
                    state.regressor(q, dq, phi1, phi2), state.remaining_regressor(q, dq),
                    state.forward_dynamics(q, dq, phi1)]
    else:
        state = NativeRobot(robot)

        def values(q, dq, phi1, phi2):
            S = state.tangent_map(q)
            Y, Yp, Yo = state.regressors(q, dq, phi1, phi2)
            return [S, Yp, Y, Yo, state.forward_dynamics(q, dq, phi1)]
    return values


def _history_differences(robot, backend: str, states) -> np.ndarray:
    """Per state, the largest relative change over the quantities between three orders."""
    rng = np.random.default_rng(7)
    count = len(states)
    shuffled = rng.permutation(count)
    orders = [np.arange(count), np.arange(count)[::-1], shuffled]
    results = []
    for order in orders:
        values = _evaluator(robot, backend)
        got: list = [None] * count
        for k in order:
            got[k] = values(*states[k])
        results.append(got)
    n_quantities = len(results[0][0])
    scale = [max(1.0, max(float(np.max(np.abs(results[0][k][i]))) for k in range(count)))
             for i in range(n_quantities)]
    diff = np.zeros(count)
    for k in range(count):
        for other in results[1:]:
            for i in range(n_quantities):
                diff[k] = max(diff[k], float(np.max(np.abs(other[k][i] - results[0][k][i]))) / scale[i])
    return diff


@pytest.mark.parametrize("name", MECHANISMS)
def test_same_state_same_model_in_any_order(name: str, backend: str) -> None:
    robot = _robot(name)
    states = [(q, dq, phi1, phi2) for q, dq, _, phi1, phi2 in random_states(robot, 24, seed=5)]
    diff = _history_differences(robot, backend, states)
    kappa = np.array([robot.create_state().closure_condition(s[0]) for s in states])
    print(f"{name} [{backend}]: worst {diff.max():.1e}, kappa up to {kappa.max():.3g}")
    assert np.all(diff <= np.maximum(HISTORY_TOL, NOISE_ULPS * EPS * kappa**2)), (diff, kappa)
    well = kappa <= 20
    assert well.sum() >= len(states) // 2  # most random states are well conditioned
    assert np.all(diff[well] <= HISTORY_TOL), diff[well]


def _towards_edge(robot, direction: np.ndarray) -> list[np.ndarray]:
    """Postures along q_ref + s d approaching the first posture that cannot be assembled."""
    probe = robot.create_state()
    lo, hi = 0.0, 3.0
    try:
        probe.full_configuration(robot.q_ref + hi * direction)
        return []  # no edge in this direction
    except AssemblyError:
        pass
    for _ in range(28):  # lo to 1e-8: enough for postures 1e-5 from the edge
        mid = 0.5 * (lo + hi)
        try:
            probe.full_configuration(robot.q_ref + mid * direction)
            lo = mid
        except AssemblyError:
            hi = mid
    return [robot.q_ref + lo * (1 - 10.0**-k) * direction for k in range(1, 6)]


_SWEEPS: dict[str, tuple] = {}


def _edge_sweep(name: str) -> tuple[list, np.ndarray, int]:
    """States approaching the workspace's edge in random directions (made once per robot)."""
    if name not in _SWEEPS:
        robot = _robot(name)
        rng = np.random.default_rng(11)
        states, edges = [], 0
        for _ in range(6):
            d = rng.standard_normal(robot.n)
            sweep = _towards_edge(robot, d / np.max(np.abs(d)))
            edges += bool(sweep)
            states += [(q, *rng.standard_normal((3, robot.n))) for q in sweep]
        kappa = np.array([robot.create_state().closure_condition(s[0]) for s in states])
        _SWEEPS[name] = (states, kappa, edges)
    return _SWEEPS[name]


@pytest.mark.parametrize("name", ["five_bar_heavy", "five_bar_nonparallel"])
def test_history_near_the_edge_of_the_workspace(name: str, backend: str) -> None:
    """A sweep into near-singular postures: differences stay within the rounding bound."""
    robot = _robot(name)
    states, kappa, edges = _edge_sweep(name)
    assert edges >= 2 and kappa.max() > 300  # the sweep does reach near-singular postures
    diff = _history_differences(robot, backend, states)
    print(f"{name} [{backend}]: kappa up to {kappa.max():.3g}, worst diff/bound "
          f"{np.max(diff / np.maximum(HISTORY_TOL, NOISE_ULPS * EPS * kappa**2)):.2f}")
    assert np.all(diff <= np.maximum(HISTORY_TOL, NOISE_ULPS * EPS * kappa**2)), (diff, kappa)


def test_parallelogram_through_its_singularity_in_any_order(five_bar, backend: str) -> None:
    """The paper's path crosses q1 = q2 (Jp singular): S and C the same in both directions."""
    t = np.concatenate([np.linspace(0.0, 18.0, 181), [1.25, 6.25, 11.25, 16.25]])  # + crossings
    q, dq, ddq = paper_trajectory(t)
    states = [(q[k], dq[k], ddq[k], dq[k]) for k in range(t.size)]
    assert min(abs(s[0][0] - s[0][1]) for s in states) < 1e-12  # exactly singular postures
    diff = _history_differences(five_bar, backend, states)
    assert np.all(diff <= HISTORY_TOL * 4), diff.max()
