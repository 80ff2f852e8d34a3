"""MuJoCo as an independent plant: clic.mujoco, the stepped plant in the Simulator, the scenarios.

Skipped without the ``mujoco`` extra; nothing here downloads anything (the models are clic's
own URDFs read by MuJoCo).
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from clic import load_robot  # noqa: E402
from clic.cli.validate import mujoco_loop_checks  # noqa: E402
from clic.errors import (  # noqa: E402
    BranchWarning,
    InvalidArgumentError,
    InvalidGainError,
    SimulationError,
    UnknownNameError,
)
from clic.mujoco import MujocoOptions, MujocoPlant  # noqa: E402
from clic.mujoco.validation import dynamics_checks  # noqa: E402
from clic.scenarios import get  # noqa: E402
from clic.scenarios.generic import generic_scenario  # noqa: E402
from clic.sim.run import run  # noqa: E402
from clic.sim.scenario import with_engine  # noqa: E402
from clic.world.environments import Spring  # noqa: E402
from clic.world.plant import Payload, Plant, PlantChanges  # noqa: E402
from tolerances import EXACT  # noqa: E402

#: [rad] CLIC with a prescribed force in both loops over 1 s (measured 1.5e-15; 1.4e-11 in 3 s)
FORCE_LOOP_TOL = 1e-9
#: [rad] the same plant through MuJoCo's own MJCF text, which prints its numbers rounded
#: (measured 1.6e-7 over 1 s)
MJCF_TOL = 1e-5
#: the table's static force against K r (the probe's inverse weight is MuJoCo's estimate of
#: the inverse mass at the contact; measured 0.2 %)
TABLE_STIFFNESS_RTOL = 0.01
#: the targets of the issue "MuJoCo as an independent plant"
THETA_TARGET, ERROR_TARGET = 0.05, 0.02
#: [N] the surface task's normal-force error target with the realism on (clic's own: 1 N)
FORCE_ERROR_TARGET = 1.0


@pytest.mark.parametrize("name", ["panda", "ur5", "five_bar"])
def test_mujoco_reads_the_same_dynamics_from_the_urdf(name: str) -> None:
    rows = dynamics_checks(load_robot(name), count=10)
    assert all(r.passed for r in rows), rows


@pytest.mark.parametrize("name", ["panda", "five_bar"])
def test_computed_torque_in_both_loops_agrees(name: str) -> None:
    robot = load_robot(name)
    with warnings.catch_warnings():  # the reference posture's run leaves the branch: noted
        warnings.simplefilter("ignore", BranchWarning)
        rows, notes = mujoco_loop_checks(name, robot, [])
    assert all(r.passed for r in rows), rows
    if robot.closures is not None:  # from its flat reference posture (a fold) MuJoCo leaves
        assert "left clic's assembly branch" in notes[0]


def test_a_prescribed_force_is_applied_at_the_frame() -> None:
    sc = generic_scenario("panda", duration=1.0)
    ours, theirs = run(sc, "clic"), run(with_engine(sc, "mujoco"), "clic")
    assert np.abs(ours.series["q"] - theirs.series["q"]).max() < FORCE_LOOP_TOL
    np.testing.assert_allclose(theirs.series["f_e"], ours.series["f_e"], atol=EXACT)
    assert theirs.params["backend"]["plant"].startswith("mujoco")


def test_the_paper_case_leaves_the_assembly_branch_and_says_so() -> None:
    with pytest.warns(BranchWarning, match="left clic's assembly branch"):
        result = run(with_engine(get("paper1"), "mujoco"), "clic", duration=0.2)
    branch = result.params["plant"]["branch"]
    assert branch["left_at"] is not None and branch["max_gap"] > 0.1


def _pressed(plant: MujocoPlant, robot, frame: str, wall, depth: float):  # type: ignore[no-untyped-def]
    """The observation with the frame ``depth`` into the wall, at rest."""
    fid = robot.frame_id(frame)
    q = get("panda_surface").q0.copy()
    p0 = robot.frame_position(q, fid)
    goal = np.array([p0[0], p0[1], wall.point[2] - depth])
    for _ in range(30):
        J = robot.frame_jacobian(q, fid)[:3]
        q = q + np.linalg.pinv(J) @ (goal - robot.frame_position(q, fid))
    plant.reset(q, np.zeros(robot.n))
    return plant.observe(0.0, np.zeros(robot.n))


def test_the_table_pushes_back_with_its_stiffness() -> None:
    sc = get("panda_surface")
    robot = sc.load_robot()
    plant = MujocoPlant(Plant(robot))
    plant.bind(sc.force, sc.frame, 1e-3, 1)
    wall = sc.force.walls[0]
    for depth in (5e-4, 2e-3):
        seen = _pressed(plant, robot, sc.frame, wall, depth)
        assert seen.f_e[2] == pytest.approx(wall.stiffness * depth, rel=TABLE_STIFFNESS_RTOL)
        # the torque on the joints is MuJoCo's own constraint force (no other constraint here)
        np.testing.assert_allclose(seen.tau_e, plant.to_tree(plant.data.qfrc_constraint),
                                   atol=EXACT)
    plant.reset(sc.q0, np.zeros(robot.n))  # above the table: no contact
    assert np.all(plant.observe(0.0, None).f_e == 0)


def test_clic_learns_the_menagerie_panda() -> None:
    result = run(get("panda_mujoco"), "clic")
    m = result.params["metrics"]
    assert m["theta_rel_error"] <= THETA_TARGET
    assert m["e_max_last2s"] <= ERROR_TARGET * m["u_peak"]
    assert "armature=0.1" in result.params["plant_changes"]
    assert result.params["unmodelled"] == []  # the armature and damping are in its columns
    # clic's own plant with the same changes: the same physics, the same learning
    ours = run(with_engine(get("panda_mujoco"), "clic"), "clic")
    assert ours.params["metrics"]["theta_rel_error"] <= THETA_TARGET


def test_the_surface_task_holds_its_contact_on_a_mujoco_table() -> None:
    from clic.sim.contact import contact_metrics

    sc = get("panda_mujoco_surface")
    result = run(sc, "clic_real")
    contact = contact_metrics(result, sc.force, sc.load_robot(), sc.cartesian, sc.trajectory,
                              sc.frame)
    assert contact["contact_losses"] == 0
    assert contact["force_error_ss"] <= FORCE_ERROR_TARGET


def test_the_controllers_two_backends_agree_on_a_mujoco_plant() -> None:
    sc = get("panda_mujoco")
    ours, ref = run(sc, "clic", duration=0.5), run(sc, "clic", duration=0.5, backend="python")
    np.testing.assert_allclose(ours.series["q"], ref.series["q"], atol=1e-9)
    assert ours.params["backend"]["controller"] == "native"


def test_bad_mujoco_input_is_refused_by_name() -> None:
    with pytest.raises(InvalidArgumentError, match="integrator"):
        MujocoOptions(integrator="leapfrog")
    with pytest.raises(InvalidGainError, match="friction_damping"):
        MujocoOptions(friction_damping=-1.0)
    robot = load_robot("panda")
    late = Plant(robot, PlantChanges(payload=Payload(1.0, "panda_hand_tcp", t_on=1.0)))
    with pytest.raises(InvalidArgumentError, match="attached at t = 1"):
        MujocoPlant(late)
    removed = Plant(robot, PlantChanges(payload=Payload(1.0, "panda_hand_tcp", t_off=2.0)))
    with pytest.raises(InvalidArgumentError, match="removed at t = 2"):
        MujocoPlant(removed)
    with pytest.raises(InvalidGainError, match="friction='viscous'"):
        Plant(load_robot("panda", friction="none"), PlantChanges(damping=1.0))
    plant = MujocoPlant(robot)
    with pytest.raises(InvalidArgumentError, match="bind"):
        plant.observe(0.0, None)
    with pytest.raises(InvalidArgumentError, match="Spring"):
        plant.bind(Spring(anchor=np.zeros(3)), "panda_hand_tcp", 1e-3, 1)
    with pytest.raises(UnknownNameError, match="engine"):
        dataclasses.replace(get("paper1"), engine="bullet")


def test_a_non_finite_state_stops_the_run_instead_of_a_silent_reset(tmp_path, monkeypatch
                                                                     ) -> None:
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT here
    robot = load_robot("panda")
    plant = MujocoPlant(robot)
    plant.bind(None, None, 1e-3, 1)
    plant.reset(robot.q_ref, np.zeros(robot.n))
    with pytest.raises(SimulationError, match="non-finite"):
        plant.step(0.0, np.full(robot.n, np.inf))


def test_without_mujoco_the_error_names_the_extra() -> None:
    code = ("import sys; sys.modules['mujoco'] = None\n"
            "import clic.mujoco, clic.scenarios\n"
            "from clic.errors import OptionalDependencyError\n"
            "try:\n    clic.mujoco.require()\nexcept OptionalDependencyError as e:\n"
            "    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert '.[mujoco]' in out.stdout


@pytest.mark.parametrize("frame", ["panda_hand_tcp", "panda_joint7", "panda_link5"])
def test_the_force_frame_is_where_clics_is(frame: str) -> None:
    """The probe body's site and centre of mass (where xfrc_applied acts) on clic's frame,
    for a fixed link, a joint frame and a link frame."""
    robot = load_robot("panda")
    plant = MujocoPlant(robot)
    plant.bind(None, frame, 1e-3, 1)
    q = robot.q_ref + 0.3
    plant.reset(q, np.zeros(robot.n))
    b = plant.built
    ours = robot.frame_position(q, robot.frame_id(frame))
    np.testing.assert_allclose(plant.data.site_xpos[b.probe_site], ours, atol=EXACT)
    np.testing.assert_allclose(plant.data.xipos[b.probe_body], ours, atol=EXACT)


def _mjcf_of(robot, tmp_path, rename: dict[str, str] | None = None, motor: bool = False):  # type: ignore[no-untyped-def]
    """The robot's own MuJoCo model written as an MJCF file (joints renamed, a motor added)."""
    plant = MujocoPlant(robot)
    plant.bind(None, None, 1e-3, 1)
    xml = plant.built.xml
    for old, new in (rename or {}).items():
        xml = xml.replace(f'name="{old}"', f'name="{new}"')
    if motor:
        first = (rename or {}).get(robot.joint_names[0], robot.joint_names[0])
        xml = xml.replace("</mujoco>", f'<actuator><motor joint="{first}"/></actuator></mujoco>')
    path = tmp_path / "robot.xml"
    path.write_text(xml)
    return path


def test_an_mjcf_file_with_a_joint_map_is_the_same_plant(tmp_path) -> None:
    robot = load_robot("panda")
    rename = {name: f"j{k}" for k, name in enumerate(robot.joint_names, start=1)}
    path = _mjcf_of(robot, tmp_path, rename, motor=True)
    sc = generic_scenario("panda", duration=1.0)
    ours = run(with_engine(sc, "mujoco"), "clic")
    theirs = run(with_engine(sc, "mujoco", MujocoOptions(mjcf=str(path), joint_map=rename)),
                 "clic")
    np.testing.assert_allclose(theirs.series["q"], ours.series["q"], atol=MJCF_TOL)
    with pytest.raises(InvalidArgumentError, match="joint_map"):
        run(with_engine(sc, "mujoco", MujocoOptions(mjcf=str(path))), "clic", duration=0.01)
    with pytest.raises(InvalidArgumentError, match="no such file"):
        MujocoOptions(mjcf=str(tmp_path / "missing.xml"))


def test_an_mjcf_file_gives_the_twin_its_joint_values(tmp_path) -> None:
    robot = load_robot("panda")
    path = _mjcf_of(Plant(robot, PlantChanges(armature=0.1, damping=1.0)).first, tmp_path)
    plant = MujocoPlant(robot, MujocoOptions(mjcf=str(path)))
    np.testing.assert_allclose(plant.twin.first.model.armature, 0.1, atol=EXACT)
    np.testing.assert_allclose(plant.twin.first.damping, 1.0, atol=EXACT)


def test_an_mjcf_file_with_other_kinematics_is_refused_by_name(tmp_path) -> None:
    robot = load_robot("panda")
    path = _mjcf_of(robot, tmp_path)
    xml = path.read_text()
    # a joint anywhere on its own axis is the same kinematics
    shifted = tmp_path / "shifted.xml"
    shifted.write_text(xml.replace('<joint name="panda_joint7"',
                                   '<joint pos="0 0 0.05" name="panda_joint7"'))
    plant = MujocoPlant(robot, MujocoOptions(mjcf=str(shifted)))
    plant.bind(None, "panda_hand_tcp", 1e-3, 1)
    cases = {
        "swapped": (xml, {"panda_joint1": "panda_joint2", "panda_joint2": "panda_joint1"},
                    "kinematics are not the URDF's"),
        "flipped": (xml.replace('<joint name="panda_joint2"',
                                '<joint axis="0 0 -1" name="panda_joint2"'), None,
                    "kinematics are not the URDF's"),
        "free": (xml.replace('<body name="panda_link0"',
                             '<body name="panda_link0">\n<freejoint name="base"/>', 1), None,
                 "weld the base"),
        "slide": (xml.replace('<joint name="panda_joint7"', '<joint type="slide" '
                              'name="panda_joint7"'), None, "not a hinge"),
        "unknown": (xml, {"panda_jointX": "j"}, "does not have"),
    }
    for name, (text, joint_map, match) in cases.items():
        file = tmp_path / f"{name}.xml"
        file.write_text(text)
        with pytest.raises(InvalidArgumentError, match=match):
            MujocoPlant(robot, MujocoOptions(mjcf=str(file), joint_map=joint_map)).bind(
                None, "panda_hand_tcp", 1e-3, 1)
    with pytest.raises(InvalidArgumentError, match="edit the file"):
        MujocoPlant(Plant(robot, PlantChanges(payload=Payload(2.0, "panda_hand_tcp"))),
                    MujocoOptions(mjcf=str(path)))
