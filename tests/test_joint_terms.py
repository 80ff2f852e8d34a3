"""Friction and armature as parameters (clic.model.joint_terms), and CLIC learning from them.

Three ways, as every model quantity: the regressor identity against the model's own M, C, g, F
(and Pinocchio's CRBA, RNEA and ABA with ``model.armature``), the two backends against each
other, and the closed loop: what the paper's controller could not learn (a torque limit, Coulomb
friction, armature) it learns once the model has the columns and the filter the applied torque.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import clic
from clic.control.clic import CLICGains
from clic.errors import InvalidArgumentError, InvalidGainError, UnknownNameError, UrdfError
from clic.model.description import RobotModel
from clic.model.joint_terms import COULOMB_VELOCITY, FRICTION_TERMS, JointTerms
from clic.model.native_robot import NativeRobot
from clic.model.paper import paper_parametrisation
from clic.model.state import Robot
from clic.model.urdf import bundled_urdf_dir
from clic.model.validation import run_checks
from clic.native import kernel
from clic.sim.run import run
from clic.sim.scenario import with_realism
from clic.world.plant import Plant, PlantChanges
from clic.world.realism import typical_sensors
from tolerances import EXACT, REGRESSOR_REL

ALL_TERMS = {"friction": "viscous+coulomb+offset", "armature": True}
#: the learning targets of the issue "CLIC for a real robot": theta~ at the end of the run
LEARNT = 0.05
#: two backends running the same closed loop (see test_native.LOOP_TOL)
LOOP_TOL = 1e-8



def _with_terms(name: str | Path, armature: float = 0.1, coulomb: float = 0.3) -> Robot:
    """A robot with every joint term a parameter and non-zero values for them (a plant's)."""
    robot = clic.load_robot(name, **ALL_TERMS)
    model = pin.Model(robot.model)
    fj = robot.friction_joints
    model.armature[fj] = armature + 0.05 * np.arange(fj.size)
    model.friction[fj] = coulomb + 0.1 * np.arange(fj.size)
    return Robot(RobotModel.with_model(robot.description, model))


@pytest.fixture(scope="module")
def passive_friction_urdf(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The five-bar with damping and Coulomb friction on its passive joints too."""
    text = (bundled_urdf_dir() / "five_bar.urdf").read_text()
    text = text.replace('<dynamics damping="0.0" friction="0.0"/>',
                        '<dynamics damping="0.05" friction="0.2"/>')
    assert text.count('friction="0.2"') == 2
    path = tmp_path_factory.mktemp("urdf") / "five_bar_passive_friction.urdf"
    path.write_text(text)
    return path


def _states(robot: Robot, count: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        q = robot.q_ref + 0.2 * rng.standard_normal(robot.n)
        yield (q, *rng.standard_normal((3, robot.n)))


@pytest.mark.parametrize("name", ["panda", "five_bar", "double_pendulum", "passive"])
def test_regressor_identities_with_friction_and_armature(name: str, passive_friction_urdf: Path) -> None:
    """Y theta = M phi1 + C phi2 + g + F, Y_p theta = M dq, Y_o theta = -C^T dq + g + F."""
    robot = _with_terms(passive_friction_urdf if name == "passive" else name)
    if name == "passive":  # every tree joint carries the terms, through S
        assert robot.friction_joints.size == robot.nv == 4
    for term in ("kv_", "fc_", "fo_", "Ia_"):
        assert any(n.startswith(term) for n in robot.full_parameter_names)
    for q, dq, phi1, phi2 in _states(robot, 8):
        M, C = robot.mass_matrix(q), robot.coriolis_matrix(q, dq)
        g, F = robot.gravity(q), robot.friction(q, dq)
        ref = M @ phi1 + C @ phi2 + g + F
        scale = max(1.0, float(np.abs(ref).max()))
        np.testing.assert_allclose(robot.regressor(q, dq, phi1, phi2) @ robot.theta, ref,
                                   rtol=0, atol=REGRESSOR_REL * scale)
        np.testing.assert_allclose(robot.regressor_full(q, dq, phi1, phi2) @ robot.pi, ref,
                                   rtol=0, atol=REGRESSOR_REL * scale)
        Yp, Yo = robot.momentum_remaining(q, dq)
        np.testing.assert_allclose(Yp @ robot.theta, M @ dq, rtol=0, atol=REGRESSOR_REL * scale)
        np.testing.assert_allclose(Yo @ robot.theta, -C.T @ dq + g + F, rtol=0,
                                   atol=REGRESSOR_REL * scale)
        # the regressor against the inverse dynamics at phi = (ddq, dq): Pinocchio's RNEA
        ddq = phi1
        np.testing.assert_allclose(robot.regressor(q, dq, ddq, dq) @ robot.theta,
                                   robot.inverse_dynamics(q, dq, ddq), rtol=0,
                                   atol=REGRESSOR_REL * scale)


def test_friction_terms_are_the_urdf_values_through_S(passive_friction_urdf: Path) -> None:
    """F = S^T (D v + F_c tanh(v / v_c) + f_o) with the URDF's damping and friction."""
    robot = clic.load_robot(passive_friction_urdf, friction="viscous+coulomb")
    D = np.array(robot.model.damping)
    Fc = np.array(robot.model.friction)
    assert Fc[robot.passive].tolist() == [0.2, 0.2] and np.all(D > 0)
    for q, dq, *_ in _states(robot, 5):
        S = robot.tangent_map(q)
        v = S @ dq
        np.testing.assert_allclose(robot.friction(q, dq),
                                   S.T @ (D * v + Fc * np.tanh(v / COULOMB_VELOCITY)),
                                   rtol=0, atol=EXACT)
    # the paper's model ignores the URDF's Coulomb friction, as it always has
    viscous = clic.load_robot(passive_friction_urdf)
    q, dq, *_ = next(_states(viscous, 1))
    S = viscous.tangent_map(q)
    np.testing.assert_allclose(viscous.friction(q, dq), S.T @ (D * (S @ dq)), rtol=0, atol=EXACT)
    none = clic.load_robot("five_bar", friction="none")
    assert not any(n.startswith("kv_") for n in none.full_parameter_names)
    np.testing.assert_array_equal(none.friction(q, dq), np.zeros(2))


def test_armature_against_pinocchio_crba_and_aba() -> None:
    """On a tree, armature is Pinocchio's model.armature: M = CRBA, ddq = ABA, and its columns."""
    robot = _with_terms("panda", coulomb=0.0)
    model = robot.model
    assert np.all(np.array(model.armature) > 0)
    bare = pin.Model(model)
    bare.armature[:] = 0.0
    data, bare_data = model.createData(), bare.createData()
    for q, dq, ddq, _ in _states(robot, 5):
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=EXACT)
        Mp = pin.crba(model, data, q)
        np.testing.assert_allclose(np.triu(M), np.triu(Mp), rtol=0, atol=EXACT)
        M0 = pin.crba(bare, bare_data, q)
        np.testing.assert_allclose(np.triu(M - M0), np.diag(model.armature), rtol=0, atol=EXACT)
        tau = robot.inverse_dynamics(q, dq, ddq)
        # ABA sees no friction: give it tau - F
        np.testing.assert_allclose(pin.aba(model, data, q, dq, tau - robot.friction(q, dq)), ddq,
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(robot.forward_dynamics(q, dq, tau), ddq, rtol=0, atol=1e-9)
    # each armature column is I_a's own torque: e_j ddq_j in the Slotine-Li form, S-free here
    names = robot.full_parameter_names
    q, dq, phi1, phi2 = next(_states(robot, 1))
    Y = robot.regressor_full(q, dq, phi1, phi2)
    for j, joint in enumerate(robot.joint_names):
        col = Y[:, names.index(f"Ia_{joint}")]
        np.testing.assert_allclose(col, np.eye(robot.n)[j] * phi1[j], rtol=0, atol=EXACT)


def test_the_paper_model_is_unchanged_by_default() -> None:
    """Without joint terms asked, the five-bar's parameters are the paper's as before."""
    robot = clic.load_robot("five_bar")
    assert robot.terms == JointTerms()
    assert robot.base.rank == 6 and robot.base.names[-2:] == ("kv_q1", "kv_q2")
    assert paper_parametrisation(robot).size == 5
    rich = clic.load_robot("five_bar", friction="viscous+coulomb+offset", armature=True)
    par = paper_parametrisation(rich)
    assert par.names[5:] == ("fc_q1", "fc_q2", "fo_q1", "fo_q2")
    # the armature of an actuated joint joins the paper's inertial parameters (theta1, theta2)
    assert any("Ia_q1" in n for n in rich.base.names) and "Ia_q1" not in par.names


def test_native_matches_python_with_joint_terms(passive_friction_urdf: Path) -> None:
    for name in ("panda", "five_bar", passive_friction_urdf):
        robot = _with_terms(name)
        nat = NativeRobot(robot)
        for q, dq, phi1, phi2 in _states(robot, 5):
            for a, b in zip(robot.regressors(q, dq, phi1, phi2), nat.regressors(q, dq, phi1, phi2),
                            strict=True):
                np.testing.assert_allclose(a, b, rtol=0, atol=EXACT * max(1.0, np.abs(a).max()))
            np.testing.assert_allclose(robot.forward_dynamics(q, dq, phi1),
                                       nat.forward_dynamics(q, dq, phi1), rtol=0, atol=EXACT)


def test_the_kernel_reads_the_friction_terms_in_clics_order() -> None:
    assert tuple(kernel().FRICTION_TERMS) == FRICTION_TERMS


def test_validation_table_passes_with_joint_terms(passive_friction_urdf: Path) -> None:
    """clic-validate's checks (constraint dynamics, the paper's closed form) with every term."""
    for robot in (clic.load_robot(passive_friction_urdf, friction="viscous+coulomb"),
                  clic.load_robot("five_bar", **ALL_TERMS)):
        failed = [c for c in run_checks(robot, count=10) if not c.passed]
        assert not failed, failed
    with pytest.raises(UrdfError, match="friction that includes 'viscous'"):
        paper_parametrisation(clic.load_robot("five_bar", friction="coulomb"))


def test_joint_terms_errors() -> None:
    with pytest.raises(UnknownNameError, match="unknown term.*'stiction'.*viscous"):
        clic.load_robot("five_bar", friction="viscous+stiction")
    with pytest.raises(InvalidArgumentError, match="names a term twice"):
        JointTerms("viscous+viscous")
    with pytest.raises(InvalidGainError, match="coulomb_velocity"):
        clic.load_robot("five_bar", friction="coulomb", coulomb_velocity=0.0)
    with pytest.raises(InvalidArgumentError, match="True or False"):
        JointTerms(armature="yes")  # type: ignore[arg-type]
    assert JointTerms("coulomb + viscous").friction == "viscous+coulomb"


def test_plant_truth_counts_what_the_model_can_express() -> None:
    """Coulomb friction and armature of a plant: in the truth with the columns, named without."""
    changes = PlantChanges(coulomb=0.5, armature=0.1)
    plain = clic.load_robot("five_bar")
    truth = Plant(plain, changes).truth(plain, plain.parametrisation())
    assert any("Coulomb" in u for u in truth.unmodelled) and any("armature" in u for u in truth.unmodelled)
    rich = clic.load_robot("five_bar", friction="viscous+coulomb", armature=True)
    par = rich.parametrisation()
    truth = Plant(rich, changes).truth(rich, par)
    assert truth.unmodelled == ()
    theta = dict(zip(par.names, truth.theta[0], strict=True))
    assert theta["fc_q1"] == theta["fc_q2"] == pytest.approx(0.5, abs=EXACT)
    other_vc = Plant(rich, dataclasses.replace(changes, coulomb_velocity=0.05)).truth(rich, par)
    assert any("v_c" in u for u in other_vc.unmodelled)


# -- the closed loop -------------------------------------------------------------------------


def test_learning_from_the_applied_torque_survives_a_torque_limit() -> None:
    """Case 1 with a 10 N m limit: the paper's y = LP[u + tau_e] learns the wrong plant."""
    sc = with_realism(clic.scenario("paper1"), torque_limit=10.0)
    command = run(sc, "clic", backend="native").metrics()["theta_rel_error"]
    applied = run(sc, "clic", backend="native", learn_from="applied").metrics()["theta_rel_error"]
    assert command > 0.5  # the fault (0.69 measured)
    assert applied <= LEARNT


def test_coulomb_columns_learn_a_coulomb_plant() -> None:
    """Case 1 with 0.5 N m of Coulomb friction: the paper's 5 parameters plus f_c per joint."""
    sc = with_realism(clic.scenario("paper1"), coulomb=0.5)
    plain = run(sc, "clic", backend="native").metrics()["theta_rel_error"]
    rich = dataclasses.replace(sc, robot_kwargs={"friction": "viscous+coulomb"})
    result = run(rich, "clic", backend="native")
    assert plain > 0.5  # the fault (0.78 measured)
    assert result.metrics()["theta_rel_error"] <= LEARNT
    assert result.theta_hat.shape[1] == 7


def test_armature_columns_learn_an_armature_plant() -> None:
    """The Panda's generic task on a plant with armature 0.1 on every joint (Menagerie's)."""
    changes = PlantChanges(armature=0.1)
    plain = dataclasses.replace(clic.generic_scenario("panda", duration=10.0), changes=changes)
    rich = dataclasses.replace(clic.generic_scenario("panda", duration=10.0, armature=True),
                               changes=changes)
    assert run(plain, "clic", backend="native").metrics()["theta_rel_error"] > 0.3
    assert run(rich, "clic", backend="native").metrics()["theta_rel_error"] <= LEARNT


def test_backends_agree_with_joint_terms_and_applied_torque() -> None:
    """The Python loop and the compiled one on the new columns, drives and learning from them."""
    sc = with_realism(clic.scenario("paper1"), torque_limit=10.0, rate_limit=1000.0, coulomb=0.5)
    sc = dataclasses.replace(sc, robot_kwargs={"friction": "viscous+coulomb", "armature": True},
                             changes=dataclasses.replace(sc.changes, armature=0.05))
    kw = {"duration": 4.5, "learn_from": "applied"}
    ref = run(sc, "clic", backend="python", **kw)
    nat = run(sc, "clic", backend="native", **kw)
    assert ref.T_e == nat.T_e
    for key in ("q", "u", "u_cmd", "theta_hat", "e"):
        a, b = nat.series[key], ref.series[key]
        assert np.abs(a - b).max() / max(1.0, np.abs(b).max()) < LOOP_TOL, key


# -- an interaction term that survives sensor noise (CLIC.interaction, clic_real) ------------


def _noisy(level: float):
    sc = clic.scenario("paper1")
    return dataclasses.replace(sc, sensors=typical_sensors(level)) if level else sc


def test_clic_real_keeps_the_paper_figure_and_survives_noise() -> None:
    """Case 1: within 10 % of the paper's CLIC ideally, below 2x clic_no_beta's error with noise."""
    ideal = run(_noisy(0), "clic_real", backend="native")
    paper_ideal = run(_noisy(0), "clic", backend="native").metrics()["e_max_last2s"]
    assert ideal.params["controller"] == "clic_real"
    assert ideal.metrics()["e_max_last2s"] <= 1.1 * paper_ideal
    noisy = run(_noisy(1.0), "clic_real", backend="native").metrics()["e_max_last2s"]
    no_beta = run(_noisy(1.0), "clic_no_beta", backend="native").metrics()["e_max_last2s"]
    paper = run(_noisy(1.0), "clic", backend="native").metrics()["e_max_last2s"]
    assert paper > 1.0  # the fault: beta switches at the noise level (5.1 measured)
    assert noisy <= 2.0 * no_beta


def test_interaction_term_backends_agree_under_noise() -> None:
    """The filtered decision and its noise dead zone, Python against the kernel, through T_e."""
    sc = _noisy(1.0)
    ref = run(sc, "clic_real", backend="python", duration=4.5)
    nat = run(sc, "clic_real", backend="native", duration=4.5)
    for key in ("u", "beta", "theta_hat", "e"):
        a, b = nat.series[key], ref.series[key]
        assert np.abs(a - b).max() / max(1.0, np.abs(b).max()) < LOOP_TOL, key


def test_interaction_term_gains_are_checked() -> None:
    robot = clic.load_robot("five_bar")
    with pytest.raises(InvalidGainError, match="beta_deadzone needs beta_filter"):
        CLICGains(beta_deadzone=3.0).checked(robot.n)
    with pytest.raises(InvalidGainError, match="beta_filter"):
        CLICGains(beta_filter=-1.0).checked(robot.n)
    with pytest.raises(UnknownNameError, match="learn_from"):
        CLICGains(learn_from="measured").checked(robot.n)


def test_an_estimate_of_the_wrong_size_names_the_parameters() -> None:
    """theta_hat0 counts parameters, not joints; the paper's is padded for the extra terms."""
    from clic.errors import ShapeError
    from clic.sim.controllers import make_controller

    sc = dataclasses.replace(clic.scenario("paper1"), parametrisation="base")
    with pytest.raises(ShapeError, match=r"theta_hat0 has shape \(5,\) but the parametrisation has p=6"):
        make_controller("clic", sc, sc.load_robot(), 1e-3, backend="python")
    rich = dataclasses.replace(clic.scenario("paper1"), robot_kwargs={"friction": "viscous+coulomb"})
    ctrl = make_controller("clic", rich, rich.load_robot(), 1e-3, backend="python")
    np.testing.assert_array_equal(ctrl.theta_hat0[5:], [0.0, 0.0])
    np.testing.assert_array_equal(ctrl.theta_hat0[:5], clic.scenario("paper1").theta_hat0)
