"""A URDF written with a robot's own parameters loads back as the same model."""

from __future__ import annotations

import numpy as np
import pytest

from clic import load_robot
from clic.cli.identify import main as identify_main
from clic.errors import InvalidArgumentError
from clic.identify.published import load_published
from clic.model.urdf_export import identified_urdf, write_urdf
from tolerances import EXACT

FRICTION = "viscous+coulomb"
RNG_SEED = 7


def _same_dynamics(a, b, rng) -> None:
    assert a.joint_names == b.joint_names
    for _ in range(5):
        q = a.q_ref + 0.3 * rng.standard_normal(a.n) if a.closures is None else a.q_ref
        dq = rng.standard_normal(a.n)
        np.testing.assert_allclose(a.mass_matrix(q), b.mass_matrix(q), rtol=0, atol=EXACT)
        np.testing.assert_allclose(a.gravity(q), b.gravity(q), rtol=0, atol=EXACT)
        np.testing.assert_allclose(a.coriolis_matrix(q, dq) @ dq, b.coriolis_matrix(q, dq) @ dq,
                                   rtol=0, atol=EXACT)


def test_a_robot_with_its_own_parameters_round_trips(tmp_path) -> None:
    """The Panda without its hand, with other links and friction: written, loaded by path."""
    robot = load_robot("panda", without=["panda_hand"], friction=FRICTION)
    pi = load_published("gaz2019").full_parameters(robot)
    n = robot.n
    pi[70:70 + n], pi[70 + n:] = np.linspace(0.1, 0.7, n), 0.2  # viscous, Coulomb
    identified = load_robot("panda", without=["panda_hand"], friction=FRICTION, parameters=pi)
    path = write_urdf(identified.description, tmp_path / "identified.urdf")
    back = load_robot(path, friction=FRICTION)
    np.testing.assert_allclose(back.pi, identified.pi, rtol=0, atol=EXACT)
    np.testing.assert_allclose(back.theta, identified.theta, rtol=0, atol=EXACT)
    _same_dynamics(back, identified, np.random.default_rng(RNG_SEED))
    assert "panda_hand" not in path.read_text()


def test_merged_and_locked_links_and_closures_keep_the_model(tmp_path) -> None:
    """The Panda with its hand (fixed links and locked fingers merged into link 7's body) and
    the five-bar (a <constraint>) load by path as they loaded by name."""
    rng = np.random.default_rng(RNG_SEED)
    for name in ("panda", "five_bar"):
        robot = load_robot(name)
        back = load_robot(write_urdf(robot.description, tmp_path / f"{name}.urdf"))
        np.testing.assert_allclose(back.pi, robot.pi, rtol=0, atol=EXACT)
        _same_dynamics(back, robot, rng)
    assert back.closures is not None


def test_what_a_urdf_cannot_hold_is_refused_or_dropped_by_name(tmp_path, capsys) -> None:
    robot = load_robot("panda", without=["panda_hand"], friction="viscous+offset", armature=True)
    pi = robot.pi.copy()
    pi[-2 * robot.n:] = 0.05  # offsets and armature
    identified = load_robot("panda", without=["panda_hand"], friction="viscous+offset",
                            armature=True, parameters=pi)
    with pytest.raises(InvalidArgumentError, match="a torque offset and armature"):
        identified_urdf(identified.description)
    back = load_robot(write_urdf(identified.description, tmp_path / "lossy.urdf", drop=True),
                      friction="viscous+offset", armature=True)
    assert np.all(back.description.offset == 0) and np.all(back.description.armature == 0)
    # the CLI asks for the consistent fit, whose links it writes
    assert identify_main([str(tmp_path / "log.npz"), "--urdf", "--out", str(tmp_path)]) == 2
    assert "add --consistent" in capsys.readouterr().err
