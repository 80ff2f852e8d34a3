"""A published model measured on a log: clic.identify.published and clic-identify --compare."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from clic import load_robot
from clic.cli.identify import main as identify_main
from clic.errors import InvalidArgumentError, ShapeError
from clic.identify import JointLog, rows
from clic.identify.fit import relative_rms
from clic.identify.published import MODELS, PublishedModel, load_published
from clic.model.joint_terms import COULOMB_VELOCITY
from clic.scenarios.generic import generic_scenario
from clic.sim.backend import resolve
from clic.sim.run import run
from clic.world.plant import PlantChanges

#: exact identities (the same numbers through two routes)
EXACT = 1e-10
#: [N m] the plant's Coulomb level, f_c tanh(dq / v_c) with v_c = COULOMB_VELOCITY; as the
#: sigmoid law, phi1 = 2 f_c, phi2 = 2 / v_c, phi3 = 0: the same function
COULOMB = 0.3
#: the truth's mean relative RMS against the URDF's on the exact log, classic form: what is
#: left is the 15 Hz filter's (LP[f(dq)] is not f(LP[dq]) for a friction this sharp; measured
#: 0.067 against 0.230, joint 7, which barely moves, 0.36)
TRUTH_RATIO = 0.5


def _model_of(robot, law: str | None, **coefficients) -> dict:
    """A published model's JSON document made from ``robot``'s own links."""
    links = {}
    bodies = [n[2:] for n in robot.full_parameter_names if n.startswith("m_")]
    for j, body in enumerate(bodies):
        inertia = robot.model.inertias[j + 1]
        about_com = np.asarray(inertia.inertia)[[0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]]
        links[body] = {"mass": inertia.mass, "com": np.asarray(inertia.lever).tolist(),
                       "inertia": about_com.tolist()}
    doc: dict = {"name": "the truth", "robot": robot.name, "links": links}
    if law is not None:
        doc["friction"] = {"law": law, "joints": list(robot.joint_names),
                           **{k: np.broadcast_to(v, robot.n).tolist()
                              for k, v in coefficients.items()}}
    return doc


def _write(tmp_path, doc, name="model.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_gaz2019_is_example_robot_datas_panda_without_its_hand() -> None:
    """The inertials example-robot-data's Panda carries are this paper's (its links' base
    parameters equal to exact identity); only its friction is the model's own."""
    robot = load_robot("panda", without=["panda_hand"], friction="viscous+coulomb+offset")
    model = load_published("gaz2019")
    assert set(MODELS) == {"gaz2019"} and model.law == "sigmoid"
    inertial = [not n.startswith(("kv_", "fc_", "fo_")) for n in robot.base.names]
    np.testing.assert_allclose(model.theta(robot)[inertial], robot.theta[inertial], rtol=0,
                               atol=EXACT)
    assert "panda_hand" in model.without and "Gaz" in model.source
    with pytest.raises(InvalidArgumentError, match="--without panda_hand"):
        model.theta(load_robot("panda"))


def test_the_sigmoid_law_is_the_published_formula() -> None:
    model = load_published("gaz2019")
    joints = list(model.joints)
    c = model.coefficients
    dq = np.linspace(-2.0, 2.0, 41)[:, None] * np.ones(7)
    formula = (c["phi1"] / (1 + np.exp(-c["phi2"] * (dq + c["phi3"])))
               - c["phi1"] / (1 + np.exp(-c["phi2"] * c["phi3"])))
    np.testing.assert_allclose(model.friction(dq, joints), formula, rtol=0, atol=EXACT)
    np.testing.assert_allclose(model.friction(np.zeros(7), joints), 0.0, atol=EXACT)
    # no overflow far out: the limits phi1 (1 - s) and -phi1 s, s = sigma(phi2 phi3)
    s = 1 / (1 + np.exp(-c["phi2"] * c["phi3"]))
    far = model.friction(np.array([[1e6] * 7, [-1e6] * 7]), joints)
    np.testing.assert_allclose(far, [c["phi1"] * (1 - s), -c["phi1"] * s], atol=EXACT)
    # a robot's other joint order is respected
    order = joints[::-1]
    np.testing.assert_allclose(model.friction(dq[:, ::-1], order)[:, ::-1], formula, atol=EXACT)
    with pytest.raises(InvalidArgumentError, match="panda_joint7"):
        model.friction(np.zeros(6), joints[:6])
    linear = PublishedModel("linear", "", "panda", (), {}, "linear", ("a", "b"),
                            {"viscous": np.array([0.1, 0.2]), "coulomb": np.array([0.3, 0.4]),
                             "offset": np.array([0.05, -0.05])})
    np.testing.assert_allclose(linear.friction(np.array([[2.0, -1.0]]), ["a", "b"]),
                               [[0.1 * 2 + 0.3 + 0.05, -0.2 - 0.4 - 0.05]], atol=EXACT)


@pytest.fixture(scope="module")
def coulomb_run():
    """The generic Panda task on a plant with Coulomb friction the model does not have."""
    sc = generic_scenario("panda", duration=4.0)
    sc = dataclasses.replace(sc, changes=PlantChanges(coulomb=COULOMB))
    result = run(sc, "clic")
    robot = sc.load_robot()
    s = result.series
    log = JointLog(s["t"], s["q"], s["dq"], s["u"], tuple(robot.joint_names), s["tau_e"],
                   "simulated")
    return robot, log


def _truth(robot) -> dict:
    """The plant as a published model: the URDF's links, its Coulomb friction as the sigmoid
    law; the URDF's viscous damping stays in the robot's own columns."""
    return _model_of(robot, "sigmoid", phi1=2 * COULOMB, phi2=2 / COULOMB_VELOCITY, phi3=0.0)


def test_the_plants_own_model_explains_its_log(coulomb_run, tmp_path) -> None:
    """Written as a published model (links and a friction law), the plant explains its exact
    log on every joint better than the URDF, which misses the Coulomb friction."""
    robot, log = coulomb_run
    dyn = resolve("auto").dynamics(robot)
    check = rows(dyn, log, "classic", held=True)
    truth = load_published(_write(tmp_path, _truth(robot)))
    with_truth = relative_rms(check.y, truth.predict(robot, check))
    links = load_published(_write(tmp_path, _model_of(robot, None), "links.json"))
    # the links alone are the URDF's base parameters without its friction columns
    rigid = np.where([n.startswith("kv_") for n in robot.base.names], 0.0, robot.theta)
    np.testing.assert_allclose(links.predict(robot, check), check.Y @ rigid, atol=EXACT)
    urdf = relative_rms(check.y, check.Y @ robot.theta)
    assert np.all(with_truth < urdf) and with_truth.mean() < TRUTH_RATIO * urdf.mean()
    filtered = rows(dyn, log, "filtered")
    with pytest.raises(InvalidArgumentError, match="classic"):
        truth.predict(robot, filtered)


def test_clic_identify_compares_a_published_model(coulomb_run, tmp_path, capsys) -> None:
    robot, log = coulomb_run
    path = tmp_path / "log.npz"
    np.savez(path, t=log.t, q=log.q, dq=log.dq, tau=log.tau, tau_e=log.tau_e,
             joint_names=np.array(robot.joint_names))
    model = _write(tmp_path, _truth(robot))
    out = tmp_path / "out"
    assert identify_main([str(path), "--robot", "panda", "--friction", "viscous",
                          "--held-torque", "--compare", str(model), "--form", "classic",
                          "--out", str(out), "--no-figure"]) == 0
    doc = json.loads((out / "identification.json").read_text())
    rms = {b["model"]: np.mean(b["rms_holdout"]) for b in doc["baselines"]}
    name = "the truth with its sigmoid friction"
    assert rms[name] < TRUTH_RATIO * rms["the URDF (panda) as loaded"]
    assert name in (out / "identification.md").read_text()
    # a model of another robot is refused before the log is read
    capsys.readouterr()
    assert identify_main([str(tmp_path / "nothing.npz"), "--robot", "panda", "--compare",
                          "gaz2019", "--out", str(out)]) == 2
    assert "--without panda_hand" in capsys.readouterr().err


def test_bad_published_models_are_refused_by_name(tmp_path) -> None:
    robot = load_robot("panda", without=["panda_hand"])
    good = _model_of(robot, "sigmoid", phi1=0.5, phi2=5.0, phi3=0.0)
    assert isinstance(load_published(_write(tmp_path, good)), PublishedModel)
    with pytest.raises(InvalidArgumentError, match="gaz2019"):
        load_published("no-such-model")
    cases = []
    bad = json.loads(json.dumps(good))
    bad["links"]["panda_link3"]["mass"] = -1.0
    cases.append((bad, InvalidArgumentError, "panda_link3"))
    bad = json.loads(json.dumps(good))
    del bad["links"]["panda_link2"]["com"]
    cases.append((bad, InvalidArgumentError, "'com'"))
    bad = json.loads(json.dumps(good))
    bad["links"]["panda_link2"]["inertia"] = [1.0, 0.0]
    cases.append((bad, ShapeError, "'inertia'"))
    bad = json.loads(json.dumps(good))
    bad["friction"]["law"] = "stribeck"
    cases.append((bad, InvalidArgumentError, "sigmoid, linear"))
    bad = json.loads(json.dumps(good))
    bad["friction"]["phi2"] = [5.0] * 6
    cases.append((bad, ShapeError, "'phi2'"))
    bad = json.loads(json.dumps(good))
    bad["friction"]["joints"] = "panda_joint1"
    cases.append((bad, InvalidArgumentError, "list of joint names"))
    bad = json.loads(json.dumps(good))
    bad["friction"]["joints"][1] = bad["friction"]["joints"][0]
    cases.append((bad, InvalidArgumentError, "twice"))
    bad = json.loads(json.dumps(good))
    bad["links"]["panda_link1"]["com"] = [0.0, "x", 0.0]
    cases.append((bad, InvalidArgumentError, "'com'"))
    bad = json.loads(json.dumps(good))
    bad["links"]["panda_link1"]["mass"] = float("nan")
    cases.append((bad, InvalidArgumentError, "non-finite"))
    for doc, error, match in cases:
        with pytest.raises(error, match=match):
            load_published(_write(tmp_path, doc, "bad.json"))
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(InvalidArgumentError, match="readable JSON"):
        load_published(tmp_path / "broken.json")
