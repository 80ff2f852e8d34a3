"""Contact scenarios: a tool pressing on a compliant surface and sliding along it.

Each holds its realism settings (environment, sensors, drives) in one place; the rules that
place the walls and build the motions are in each factory's docstring; no number is tuned to a
result.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ..control.cartesian import CartesianImpedance, cartesian_target, natural_frequency
from ..control.impedance import ImpedanceModel
from ..control.trajectory import Phased, Sum, SumOfSines, Trajectory
from ..errors import AssemblyError
from ..model.description import load_robot
from ..model.state import Robot
from ..sim.contact import implied_force
from ..sim.scenario import Scenario
from ..world.drives import Actuators
from ..world.environments import Wall
from ..world.realism import typical_sensors
from .generic import generic_scenario
from .paper import PAPER_GAMMA, paper_case

#: [s] the approach to the surface (quintic blend from rest at the free posture)
APPROACH = 1.0


#: [m] gap between the tool and the surface at the start
START_GAP = 0.003


#: [N] the contact force the target impedance implies at the pressed posture; [m] the depth's
#: tolerance; the bracket's doublings at most
PRESS_FORCE, PRESS_TOL, PRESS_ITERATIONS = 5.0, 1e-7, 10


#: the sliding motion: amplitudes [m] and periods [s] of two sines along the surface
SLIDE_AMPLITUDE, SLIDE_PERIOD = (0.02, 0.01), (2.0, 0.9)


def inverse_kinematics(robot: Robot, frame: str, target: NDArray[np.float64],
                       q0: NDArray[np.float64], iterations: int = 50) -> NDArray[np.float64]:
    """Q near q0 with the frame's position at ``target`` (damped least squares, 1e-12 m).

    Raises:
        AssemblyError: if the target is not reached (outside the workspace).

    """
    q = np.array(q0, dtype=float)
    for _ in range(iterations):
        err = target - robot.frame_position(q, frame)
        if np.linalg.norm(err) < 1e-12:
            return q
        J = robot.frame_jacobian(q, frame)[:3]
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-12 * np.eye(3), err)
    raise AssemblyError(f"{robot.name}: {frame} cannot reach {target} from {q0} "
                        f"(residual {np.linalg.norm(err):.2e} m)")


def _planar_rows(robot: Robot, frame: str, q: NDArray[np.float64]) -> NDArray[np.intp]:
    """The world axes the frame moves along (a planar mechanism moves along two)."""
    J = robot.frame_jacobian(q, frame)[:3]
    return np.flatnonzero(np.abs(J).max(axis=1) > 1e-9)


def _press_and_slide(robot: Robot, frame: str, home: NDArray[np.float64], normal: NDArray,
                     tangent: NDArray, impedance: ImpedanceModel | CartesianImpedance,
                     stiffness: float
                     ) -> tuple[Wall, Trajectory, NDArray[np.float64], float]:
    """The surface, the desired motion and the start posture of a press-and-slide task.

    The surface (outward ``normal``) lies START_GAP from the frame at ``home``; q_d blends in
    APPROACH s from ``home`` to the posture whose frame is ``depth`` behind the surface, with
    depth such that the target impedance's equilibrium with the surface presses PRESS_FORCE
    (:func:`clic.sim.contact.implied_force`, the posture by IK from ``home``; bracketed from
    the target stiffness at the frame, (J Kd^-1 J^T)^-1 along the normal, in series with the
    surface's, then Brent's method; where the equilibrium jumps between branches, as Panda's
    soft wrist makes it do near 5 N, the depth is that of the jump and the force the lower
    branch's, 4.87 N); then two sines along ``tangent``
    (SLIDE_AMPLITUDE, SLIDE_PERIOD, mapped to the joints by J^+ at the pressed posture) fade in
    over one second.
    """
    p_home = robot.frame_position(home, frame)
    J = robot.frame_jacobian(home, frame)[:3]
    rows = _planar_rows(robot, frame, home)
    if isinstance(impedance, CartesianImpedance):  # its translational axes' compliance
        lin = impedance.rows[impedance.rows < 3]
        compliance = np.linalg.inv(impedance.kd)[:lin.size, :lin.size]
        k_target = 1.0 / float(normal[lin] @ compliance @ normal[lin])
    else:
        Jr = J[rows]
        compliance = Jr @ np.diag(1.0 / impedance.kd) @ Jr.T  # frame displacement per unit force
        k_target = 1.0 / float(normal[rows] @ compliance @ normal[rows])
    k_series = 1.0 / (1.0 / k_target + 1.0 / stiffness)
    surface = p_home - START_GAP * normal
    wall = Wall(surface, normal, stiffness=stiffness, damping=_damping(stiffness),
                law="hunt_crossley", exponent=1.0, mu=0.2, v_slip=1e-3)
    # the depth of q_d's frame behind the surface at which the target impedance's equilibrium
    # presses PRESS_FORCE (clic.sim.contact.implied_force; IK from home each time, so the
    # posture is a function of the depth): bracketed from the linear estimate, then Brent
    def excess(depth: float) -> float:
        q = inverse_kinematics(robot, frame, surface - depth * normal, home)
        return implied_force(robot, frame, wall, impedance, q) - PRESS_FORCE

    lo, hi = 0.0, PRESS_FORCE / k_series
    for _ in range(PRESS_ITERATIONS):
        if excess(hi) >= 0:
            break
        lo, hi = hi, 2.0 * hi
    else:
        raise AssemblyError(f"{robot.name}: no posture presses {PRESS_FORCE} N on the surface "
                            f"(up to a depth of {hi:.3f} m)")
    depth = float(scipy.optimize.brentq(excess, lo, hi, xtol=PRESS_TOL))
    q_in = inverse_kinematics(robot, frame, surface - depth * normal, home)
    Jin = robot.frame_jacobian(q_in, frame)[:3]
    along = np.linalg.pinv(Jin) @ tangent  # joint motion per metre along the surface
    n = robot.n
    rest = SumOfSines(home, np.zeros((n, 1)), np.ones((n, 1)), np.zeros((n, 1)))
    pressed = SumOfSines(q_in, np.zeros((n, 1)), np.ones((n, 1)), np.zeros((n, 1)))
    slide = SumOfSines(np.zeros(n), np.stack([a * along for a in SLIDE_AMPLITUDE], axis=1),
                       np.tile(SLIDE_PERIOD, (n, 1)), np.tile([0.0, 0.5], (n, 1)))
    still = SumOfSines(np.zeros(n), np.zeros((n, 1)), np.ones((n, 1)), np.zeros((n, 1)))
    traj = Sum(Phased(rest, pressed, 0.0, APPROACH), Phased(still, slide, APPROACH, 1.0))
    return wall, traj, home, depth


def _damping(stiffness: float) -> float:
    """[N s/m per m] Hunt-Crossley damping lambda = 1.5 c k, c = 0.2 s/m.

    Marhefka and Orin's rule: c relates to the restitution coefficient (about 0.8 at 1 m/s).
    """
    return 1.5 * 0.2 * stiffness


#: [rad] Franka's "ready" posture (libfranka's examples): elbow bent, tool pointing down
PANDA_READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def five_bar_wall() -> Scenario:
    """The paper's robot and Case 1 impedance pressing P into a wall and sliding along it.

    Home q = (0, 1) (P at (1.074, 0.505) m, well-conditioned); the wall's outward normal is
    -x (P pushes along +x), stiffness 2e4 N/m; the desired motion of :func:`_press_and_slide`;
    the paper's CLIC gains and theta_hat(0) in its 5-parameter model; 12 s.
    """
    sc = paper_case(1)
    robot = load_robot("five_bar")
    home = np.array([0.0, 1.0])
    wall, traj, q0, _ = _press_and_slide(robot, "P", home, np.array([-1.0, 0.0, 0.0]),
                                         np.array([0.0, 1.0, 0.0]), sc.impedance, 2e4)
    return dataclasses.replace(sc, name="five_bar_wall", trajectory=traj, force=wall, q0=q0,
                               duration=12.0)


#: libfranka's cartesian_impedance_control example: translational [N/m] and rotational
#: [N m/rad] stiffness of the tool
FRANKA_STIFFNESS = (150.0, 10.0)
#: [N/m] panda_surface's table
TABLE_STIFFNESS = 3e4
#: [ticks] the measurement delay the Panda's target is designed for (a real arm's one tick)
DESIGN_DELAY = 1


def design_lag(dt: float) -> float:
    """[s] the lag of a real arm's force measurement the Panda's target is designed for.

    DESIGN_DELAY ticks, half a tick of sampling, and the time constant 1 / (2 pi f_c) of the
    force filter of :func:`~clic.world.realism.typical_sensors` (f_c = 200 Hz): 2.3 ms at 1 kHz.
    """
    cutoff = typical_sensors(1.0).force_cutoff
    return dt * (DESIGN_DELAY + 0.5) + 1.0 / (2.0 * np.pi * cutoff)


def panda_surface(armature: bool = False) -> Scenario:
    """Panda presses its tool on a compliant table (3e4 N/m, mu = 0.2) and slides along x.

    Home: Franka's "ready" posture PANDA_READY (tool pointing down). The target is Cartesian
    at the tool frame, position and orientation (:func:`~clic.control.cartesian.cartesian_target`):
    libfranka's stiffness FRANKA_STIFFNESS; Md the arm's own Cartesian inertia Lambda at home;
    Bd critical from Md and Kd, plus k lag along the table's normal for the lag of a real
    arm's force measurement (:func:`design_lag`); the null space pulled toward the desired
    joint motion. CLIC's feedback k2 = 2 omega_t diag M(home), omega_t the target's fastest
    mode (:func:`~clic.control.cartesian.natural_frequency`, 39 rad/s, the tool's rotation),
    so that the tracking loop is as fast as what it tracks; the other gains and theta_hat(0)
    are the generic scenario's (:func:`generic_scenario`) with the paper's gamma = 2, whose
    joint target (Md = diag M(home), ...) the baselines keep (they have no Cartesian one). The
    table's normal +z, START_GAP below the tool; the desired motion of
    :func:`_press_and_slide`, pressing PRESS_FORCE with the Cartesian target; the drives
    limited to the URDF effort; 10 s. (With the joint target of earlier versions any sensor
    effect made the contact diverge within 0.5 s: Md = diag M is 0.0067 kg m^2 on joint 7.)
    ``armature``: the model has armature columns (for a plant with rotor inertia).
    """
    sc = generic_scenario("panda", duration=10.0, excitation="none", home=PANDA_READY,
                          gamma=PAPER_GAMMA, armature=armature)
    robot = sc.load_robot()
    frame = sc.frame or "panda_hand_tcp"
    k_lin, k_rot = FRANKA_STIFFNESS
    normal = np.array([0.0, 0.0, 1.0])
    target = cartesian_target(robot, frame, PANDA_READY, [k_lin] * 3 + [k_rot] * 3, axes="pose",
                              contact=(TABLE_STIFFNESS, normal), lag=design_lag(1e-3))
    wall, traj, q0, _ = _press_and_slide(robot, frame, PANDA_READY, normal,
                                         np.array([1.0, 0.0, 0.0]), target, TABLE_STIFFNESS)
    k2 = 2.0 * natural_frequency(target) * np.diag(robot.mass_matrix(PANDA_READY))
    gains = {name: ({**g, "k2": k2} if "k2" in g else g) for name, g in sc.gains.items()}
    return dataclasses.replace(sc, name="panda_surface", trajectory=traj, force=wall, q0=q0,
                               task=None, actuators=Actuators("urdf"), cartesian=target,
                               gains=gains)
