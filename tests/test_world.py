"""The world around the loop: environments, sensors, drives, plant changes, re-learning."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from clic import load_robot
from clic.control.base import Controller
from clic.control.trajectory import Desired
from clic.errors import InvalidArgumentError, InvalidGainError, ShapeError, UnknownNameError
from clic.native import available
from clic.scenarios import get
from clic.scenarios.generic import generic_scenario
from clic.sim.controllers import make_controller
from clic.sim.run import run
from clic.sim.scenario import with_realism
from clic.sim.simulator import Simulator
from clic.world.drives import Actuators
from clic.world.environments import Environment, LinearAnchor, PrescribedForce, Spring, Wall
from clic.world.plant import Payload, Plant, PlantChanges
from clic.world.sensors import Sensors
from tolerances import EXACT

ROOT = Path(__file__).resolve().parents[1]
needs_native = pytest.mark.skipif(not available(), reason="CLIC_DISABLE_NATIVE=1: no kernel")
#: the closed loops of the two backends agree to this (the model to EXACT; a loop integrates)
LOOP = 1e-8

#: every sensor and drive effect on, at the levels of clic.world.realism.typical_sensors(1) and beyond
EVERYTHING = dict(
    sensors=Sensors(encoder_counts=2**18, q_noise=1e-5, velocity_cutoff=100.0,
                    force_noise=0.1, force_bias=(0.05, -0.02, 0.0), force_cutoff=200.0,
                    delay=1, seed=7),
    actuators=Actuators(torque_limit=30.0, rate_limit=1000.0, delay=1),
    changes=PlantChanges(coulomb=0.02, armature=0.005, inertia_scale={"q1": 1.1}))


def _wall_force(p, v, point, normal, k, d, mu, v_slip):
    """Hunt-Crossley (exponent 1) with regularised Coulomb friction, written out again."""
    delta = (point - p) @ normal
    out = np.zeros_like(p)
    inside = delta > 0
    fn = np.maximum(0.0, k * delta + d * delta * (-(v @ normal)))
    fn = np.where(inside, fn, 0.0)
    vt = v - np.outer(v @ normal, normal)
    ft = -mu * fn[:, None] * vt / np.sqrt(np.sum(vt * vt, axis=1) + v_slip**2)[:, None]
    out = fn[:, None] * normal + ft
    return out


def test_logged_force_is_the_environment_law_of_the_logged_frame_state(backend):
    sc = get("five_bar_wall")
    wall = sc.force
    anchor = LinearAnchor([1.0, 0.6, 0.0], [0.0, 0.01, 0.0])
    spring = Spring(anchor, np.diag([30.0, 20.0, 10.0]), 2.0)
    prescribed = PrescribedForce(lambda t: np.array([0.5 * np.sin(t), 0.2, 0.0]))
    env = wall + spring + prescribed
    r = run(dataclasses.replace(sc, force=env), "clic", duration=2.0, backend=backend)
    p, v, t = r.p_frame, r.v_frame, r.t
    expected = _wall_force(p, v, wall.point, wall.normal, wall.stiffness, wall.damping, wall.mu,
                           wall.v_slip)
    a = anchor.start + np.outer(t, anchor.velocity)
    expected += (a - p) @ np.diag([30.0, 20.0, 10.0]) + 2.0 * (anchor.velocity - v)
    expected += np.stack([0.5 * np.sin(t), np.full_like(t, 0.2), np.zeros_like(t)], axis=1)
    assert np.abs(r.f_e - expected).max() <= EXACT * max(1.0, np.abs(expected).max())
    assert (wall.penetration(p) > 0).sum() > 500  # the run pressed on the wall for 0.5 s
    # and tau_e is J^T f_e at the logged q
    robot = load_robot("five_bar")
    for k in (0, 700, 1500, 2000):
        J = robot.frame_jacobian(r.q[k], "P")[:3]
        assert np.allclose(r.tau_e[k], J.T @ r.f_e[k], rtol=0, atol=1e-10)


@pytest.mark.parametrize("law", ["kelvin_voigt", "hunt_crossley"])
def test_a_wall_never_pulls(law):
    rng = np.random.default_rng(0)
    wall = Wall([0.0, 0.0, 0.0], [0.0, 0.3, 1.0], stiffness=1e4, damping=500.0, law=law,
                exponent=1.5, mu=0.5)
    for _ in range(2000):
        p = rng.normal(scale=0.01, size=3)
        v = rng.normal(scale=2.0, size=3)  # withdrawing fast: Kelvin-Voigt would pull
        f = wall.force(0.0, p, v)
        assert f @ wall.normal >= 0.0
        if wall.penetration(p) <= 0:
            assert not f.any()


class _Passive(Controller):
    """Zero torque: the robot alone with the wall."""

    name = "passive"

    def __init__(self, n: int) -> None:
        self.n = n
        self.desired = Desired(np.zeros(n), np.zeros(n), np.zeros(n))
        self.telemetry = {"q_r": np.zeros(n), "e2": np.zeros(n), "theta_hat": np.ones(1)}

    def reset(self, t, q, dq, tau_e):  # type: ignore[no-untyped-def]
        pass

    def step(self, t, q, dq, tau_e):  # type: ignore[no-untyped-def]
        return np.zeros(self.n)


def test_a_damped_wall_dissipates_energy_on_a_passive_robot():
    """Robot energy + the wall's stored k delta^2 / 2 never grows; the bounce loses energy."""
    robot = load_robot("five_bar")
    q0 = np.array([0.0, 1.0])
    J = robot.frame_jacobian(q0, "P")[:2]
    dq0 = np.linalg.solve(J, [0.3, 0.0])  # P moves at 0.3 m/s along +x, into the wall
    p0 = robot.frame_position(q0, "P")
    wall = Wall(p0 + [0.002, 0, 0], [-1.0, 0.0, 0.0], stiffness=2e4, damping=60.0)
    sim = Simulator(robot.create_state(), _Passive(2), get("paper1").impedance, wall, "P",
                    dt=1e-4, backend="python", guard=None)
    r = sim.run(q0, dq0, 0.08)
    assert (wall.penetration(r.p_frame) > 0).any() and wall.penetration(r.p_frame)[-1] < 0
    data = robot.model.createData()
    energy = []
    for q, dq, p in zip(r.q, r.dq, r.p_frame, strict=True):
        x = robot.full_configuration(q)
        kinetic = 0.5 * dq @ robot.mass_matrix(q) @ dq
        stored = 0.5 * wall.stiffness * max(0.0, float(wall.penetration(p))) ** 2
        energy.append(kinetic + pin.computePotentialEnergy(robot.model, data, x) + stored)
    energy = np.array(energy)
    assert np.diff(energy).max() <= 1e-9 * energy[0]  # never grows (RK4 error below that)
    assert energy[-1] < 0.99 * energy[0]  # the damper took some of it


def test_seeded_runs_repeat_and_seeds_differ(backend):
    sc = dataclasses.replace(get("five_bar_wall"), **EVERYTHING)
    a = run(sc, "clic", duration=0.5, backend=backend)
    b = run(sc, "clic", duration=0.5, backend=backend)
    c = run(with_realism(sc, sensor_seed=8), "clic", duration=0.5, backend=backend)
    for key in ("q", "q_meas", "dq_meas", "f_e_meas", "u", "theta_hat"):
        assert np.array_equal(a.series[key], b.series[key]), key
    assert not np.array_equal(a.q_meas, c.q_meas)
    assert not np.array_equal(a.f_e_meas, c.f_e_meas)


@needs_native
def test_backends_agree_on_five_bar_wall_with_every_effect_on():
    sc = dataclasses.replace(get("five_bar_wall"), **EVERYTHING)
    a = run(sc, "clic", duration=2.0, backend="native")
    b = run(sc, "clic", duration=2.0, backend="python")
    assert a.params["backend"]["loop"] == "native" and b.params["backend"]["loop"] == "python"
    assert set(a.series) == set(b.series)
    for key in a.series:
        scale = max(1.0, float(np.abs(b.series[key]).max()))
        assert np.abs(a.series[key] - b.series[key]).max() <= LOOP * scale, key
    # every effect did act
    assert not np.array_equal(a.q_meas, a.q) and not np.array_equal(a.u_cmd, a.u)
    assert np.abs(a.f_e_meas - a.f_e).max() > 0.01


def test_measurements_follow_their_definitions():
    """Quantisation, delay, bias and the drives' limits, checked on the log (Python loop)."""
    sens = Sensors(encoder_counts=4096, force_bias=(1.0, 0.0, 0.0), delay=2)
    act = Actuators(torque_limit=3.0, rate_limit=500.0, delay=1)
    sc = dataclasses.replace(get("five_bar_wall"), sensors=sens, actuators=act)
    r = run(sc, "clic", duration=0.3, backend="python")
    res = 2 * np.pi / 4096
    k = np.arange(r.t.size)
    src = np.maximum(k - 2, 0)
    assert np.allclose(r.q_meas, res * np.round(r.q[src] / res), rtol=0, atol=1e-15)
    assert np.allclose(r.f_e_meas, r.f_e[src] + [1.0, 0.0, 0.0], rtol=0, atol=1e-12)
    assert np.abs(r.u).max() <= 3.0 + 1e-15
    assert np.abs(np.diff(r.u, axis=0)).max() <= 500.0 * 1e-3 + 1e-12
    expected_first = np.clip(r.u_cmd[0], -3, 3)
    assert np.allclose(r.u[0], expected_first) and np.allclose(r.u[1], r.u[0] + np.clip(
        np.clip(r.u_cmd[0], -3, 3) - r.u[0], -0.5, 0.5))


#: relative spread of the paper's metrics between machines, all else equal. From about 6.5 s
#: Case 1's encouragement term switches at the sample rate (e2^T tau_e hovers in [0, eps]), so
#: the last bit of a BLAS result (OpenBLAS picks its kernels by CPU) changes the switching
#: pattern: on an AMD EPYC the files' runs give e_max_last2s 3.2 % (Case 1) and 1.4 % (Case 2)
#: off, e_rms 8.6e-7, theta 1.8e-7, u_peak 2.4e-14; on the machine that wrote the file, 1e-9
CROSS_MACHINE = {"e_max_last2s": 0.05, "e_rms": 1e-5, "theta_rel_error": 1e-5, "u_peak": 1e-9}


def test_paper_numbers_are_unchanged_by_the_world():
    book = json.loads((ROOT / "docs" / "paper" / "metrics.json").read_text())["runs"]
    for case in (1, 2):
        r = run(get(f"paper{case}"), "clic", duration=18.0, backend="auto")
        ref = book[f"case{case}_clic_1000"]
        for key, rel in CROSS_MACHINE.items():
            assert r.params["metrics"][key] == pytest.approx(ref[key], rel=rel, abs=1e-12), key


def test_payload_changes_the_plant_not_the_model():
    robot = load_robot("panda")
    payload = Payload(1.5, "panda_hand_tcp", com=(0, 0, 0.05), inertia=(0.002,) * 3, t_on=1.0)
    plant = Plant(robot, PlantChanges(payload=payload))
    assert [t for t, _ in plant.phases] == [0.0, 1.0]
    q, dq, ddq = np.full(7, 0.3), np.linspace(-1, 1, 7), np.linspace(1, -1, 7)
    after = plant.robot_at(1.0)
    # the model's regressor with the plant's parameters in the model's base is the plant
    assert np.allclose(robot.regressor(q, dq, ddq, dq) @ plant.theta_in(robot, 1.0),
                       after.inverse_dynamics(q, dq, ddq), rtol=0, atol=1e-10)
    assert plant.robot_at(0.5) is plant.phases[0][1]
    # the extra weight: 1.5 kg at the tool, seen by the gravity torque
    assert np.abs(after.gravity(q) - robot.gravity(q)).max() > 1.0
    assert robot.theta is not after.theta and np.array_equal(robot.theta, load_robot("panda").theta)


def test_bad_world_input_is_refused_with_the_fix():
    with pytest.raises(ShapeError, match="normal is zero"):
        Wall([0, 0, 0], [0, 0, 0])
    with pytest.raises(UnknownNameError, match="law"):
        Wall([0, 0, 0], [0, 0, 1], law="rubber")
    with pytest.raises(InvalidGainError, match="symmetric positive semi-definite"):
        Spring([0, 0, 0], -1.0)
    with pytest.raises(InvalidGainError, match="delay"):
        Sensors(delay=-1)
    with pytest.raises(InvalidGainError, match="encoder_counts"):
        Sensors(encoder_counts=0)
    with pytest.raises(InvalidGainError, match="t_off"):
        Payload(1.0, "P", t_on=2.0, t_off=1.0)
    with pytest.raises(UnknownNameError, match="inertia_scale"):
        Plant(load_robot("five_bar"), PlantChanges(inertia_scale={"nope": 2.0}))
    with pytest.raises(InvalidGainError, match="delay"):
        Sensors(delay=float("nan"))
    with pytest.raises(InvalidGainError, match="seed"):
        Sensors(seed=float("inf"))
    with pytest.raises(InvalidGainError, match="delay"):
        Actuators(delay=10**9)
    with pytest.raises(InvalidGainError, match="t_off"):
        Payload(1.0, "P", t_off=float("inf"))
    with pytest.raises(InvalidGainError, match="principal moments"):
        Payload(1.0, "P", inertia=(1.0, 0.0, 0.0))
    with pytest.raises(InvalidGainError, match="coulomb"):
        PlantChanges(coulomb=float("nan"))
    with pytest.raises(UnknownNameError, match="unknown scenario"):
        get("moon_landing")
    sc = get("five_bar_wall")
    with pytest.raises(InvalidArgumentError, match="torque_limit is given twice"):
        ctrl = make_controller("clic", sc, sc.load_robot(), 1e-3, backend="python")
        Simulator(sc.load_robot(), ctrl, sc.impedance, sc.force, "P", torque_limit=1.0,
                  actuators=Actuators(torque_limit=2.0))


class _Push(Environment):
    """A user's own environment: only ``force`` (the kernel cannot evaluate it)."""

    def force(self, t, p, v):  # type: ignore[no-untyped-def]
        return np.array([5.0 * np.sin(t), 1.0, 0.0]) - 10.0 * v


def test_a_users_own_environment_acts_on_both_backends(backend):
    sc = dataclasses.replace(get("paper1"), force=_Push())
    r = run(sc, "clic", duration=0.3, backend=backend)
    expected = np.stack([5.0 * np.sin(r.t), np.ones_like(r.t), np.zeros_like(r.t)], axis=1)
    assert np.abs(r.f_e - (expected - 10.0 * r.v_frame)).max() <= EXACT
    # the Python loop evaluates it (with the compiled tick and plant on the native backend)
    assert r.params["backend"] == {"plant": backend, "controller": backend, "loop": "python"}


def test_prismatic_joints_are_not_quantised_as_angles(tmp_path):
    from builders import chain, write

    text = chain(2).replace('<joint name="j2" type="revolute"', '<joint name="j2" type="prismatic"', 1)
    assert 'type="prismatic"' in text
    robot = load_robot(write(tmp_path, text))
    sens = Sensors(encoder_counts=16)  # coarse: 0.39 rad per count
    sim = Simulator(robot, _Passive(2), get("paper1").impedance, None, None, dt=1e-3,
                    backend="python", sensors=sens, guard=None)
    assert sim.revolute.tolist() == [True, False]
    r = sim.run([0.1, 0.0123], [0.0, 0.0], 0.002)
    assert r.q_meas[0, 1] == r.q[0, 1]  # the prismatic joint is read exactly
    assert r.q_meas[0, 0] == 0.0  # the revolute one to the nearest of 16 counts


@needs_native
def test_relearning_backends_agree():
    """The re-learning rule re-arms at the same tick on both backends, theta_hat to 1e-8."""
    sc = generic_scenario("double_pendulum", duration=8.0)
    sc = dataclasses.replace(sc, changes=PlantChanges(payload=Payload(0.5, sc.frame, t_on=4.0)))
    runs = [run(sc, "clic", backend=b, relearn=0.05) for b in ("native", "python")]
    assert runs[0].params["rearm_times"] == runs[1].params["rearm_times"]
    assert runs[0].params["rearm_times"], "the rule did not fire: the test does not test it"
    assert np.abs(runs[0].theta_hat - runs[1].theta_hat).max() <= LOOP


@needs_native
def test_panda_payload_relearns_and_the_frozen_rule_does_not():
    sc = get("panda_payload")
    plant = Plant(sc.load_robot(), sc.changes)
    truth = plant.theta_in(sc.load_robot(), 10.0)
    out = {}
    for rule in (None, 0.05):
        r = run(sc, "clic", backend="native", relearn=rule)
        e = np.abs(r.e).max(axis=1)
        out[rule] = (np.linalg.norm(r.theta_hat[-1] - truth) / np.linalg.norm(truth),
                     e[(r.t >= 4.0) & (r.t < 5.0)].max(), e[r.t >= 13.0].max())
    err, before, after = out[0.05]
    assert err < 0.05 and after < 2 * before
    err, before, after = out[None]
    assert err > 0.05 and after > 10 * before


def test_the_implied_force_is_the_press_force_the_scenario_asked_for():
    """five_bar_wall sets its depth from the linearised target and wall stiffnesses in series
    (PRESS_FORCE); the equilibrium solved on the nonlinear model agrees to the linearisation."""
    from clic.scenarios.contact import APPROACH, PRESS_FORCE
    from clic.sim.contact import implied_force

    sc = get("five_bar_wall")
    pressed = sc.trajectory(APPROACH)  # the approach is over, the slide not yet begun
    f = implied_force(sc.load_robot(), "P", sc.force, sc.impedance, pressed.q)
    assert f == pytest.approx(PRESS_FORCE, rel=0.05)
    assert f > 0


def test_a_plant_with_other_joint_damping_counts_it_in_the_truth():
    """PlantChanges.damping replaces the URDF's viscous damping: the plant's dynamics use it,
    and the controller's kv parameters are measured against it."""
    robot = load_robot("panda")
    plant = Plant(robot, PlantChanges(damping=1.0, armature=0.1))
    twin = plant.first
    q, dq = robot.q_ref, np.linspace(-1.0, 1.0, robot.n)
    np.testing.assert_allclose(twin.friction(q, dq), 1.0 * dq, atol=EXACT)
    names = list(robot.full_parameter_names)
    pi = plant.full_parameters_in(robot, 0.0)
    kv = [pi[names.index(f"kv_{j}")] for j in robot.joint_names]
    np.testing.assert_allclose(kv, 1.0, atol=EXACT)
    assert plant.with_joint_values(damping=2.0).first.damping[0] == 2.0
    assert "damping" in plant.changes.summary()
    with pytest.raises(InvalidGainError, match="damping"):
        PlantChanges(damping=-1.0)
