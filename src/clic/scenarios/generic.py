"""The generic scenario of any robot: rules instead of per-robot numbers (:func:`generic_scenario`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..control.excitation_design import (
    MAX_TRANSMISSION,
    ExcitationDesign,
    design_excitation,
    max_transmission,
)
from ..control.impedance import ImpedanceModel
from ..control.trajectory import Phased, Sum, SumOfSines, Trajectory
from ..errors import InvalidGainError, UnknownNameError, UrdfError
from ..model.description import load_robot
from ..model.state import Robot
from ..sim.backend import Backend, resolve
from ..sim.diagnosis import adaptation_load, largest_learning_rate
from ..sim.guard import DivergenceGuard, gravity_over_effort, placeholder_message
from ..sim.scenario import Scenario
from ..sim.simulator import DEFAULT_GUARD
from ..util.arguments import as_vector, positive
from ..world.profiles import ScaledPaperForce
from .paper import ADAPTIVE_GAMMA, PAPER_GAMMA

#: tool-frame names tried first by :func:`generic_scenario` (common URDF conventions)
TOOL_FRAMES = ("tool0", "panda_hand_tcp", "tcp", "ee_link", "end_effector", "C", "P")


def default_frame(robot: Robot) -> str:
    """The tool frame: a conventional tool name if present, else the last link of the chain."""
    names = [f.name for f in robot.model.frames]
    for name in TOOL_FRAMES:
        if name in names:
            return name
    bodies = [f for f in robot.model.frames if f.type == pin.FrameType.BODY]
    deepest = max(bodies, key=lambda f: (f.parentJoint, robot.model.frames.tolist().index(f)))
    return str(deepest.name)


def home_posture(robot: Robot) -> NDArray[np.float64]:
    """Zero posture moved 10 % of the range inside finite joint limits."""
    lo, hi = robot.lower, robot.upper
    limited = (hi > lo) & (hi - lo < 1e3)
    margin = 0.1 * (hi - lo)
    return np.where(limited, np.clip(np.zeros(robot.n), lo + margin, hi - margin), 0.0)


#: what generic_scenario excites the robot with (see its docstring)
EXCITATIONS = ("designed", "dither", "none")


#: [s] the generic scenario's excitation window tau_d (and the designed motion's period)
GENERIC_TAU_D = 2.0


#: [s] the designed motion fades in from rest over EXCITATION_FADE (a run starts at rest), lasts
#: until EXCITATION_PHASE (two windows after the fade) and blends into the task over
#: EXCITATION_BLEND
EXCITATION_FADE = 1.0


EXCITATION_PHASE, EXCITATION_BLEND = EXCITATION_FADE + 2 * GENERIC_TAU_D, 1.0


#: amplitude of the designed motion added to the task as a dither, relative to the design
DITHER_FRACTION = 0.2


_DESIGNS: dict[tuple, ExcitationDesign] = {}


def designed_excitation(robot: Robot, backend: str | Backend = "auto") -> ExcitationDesign:
    """The excitation designed for ``robot`` around its home posture (made once per process).

    :func:`clic.control.excitation_design.design_excitation` with period GENERIC_TAU_D and its
    default limits, seed and evaluation budget, evaluated by the ``backend``'s model; the same
    robot (with the same joint terms) gives the same design.
    """
    key = (str(robot.source.path), robot.locked_joints, robot.terms)
    if key not in _DESIGNS:
        _DESIGNS[key] = design_excitation(robot, home_posture(robot), period=GENERIC_TAU_D,
                                          dynamics=resolve(backend).dynamics(robot))
    return _DESIGNS[key]


#: what generic_scenario does with the URDF's effort limits (see its docstring)
EFFORT_LIMITS = ("urdf", "ignore")


def generic_scenario(robot_name: str, frame: str | None = None, duration: float = 5.0,
                     locked_joints: list[str] | None = None, excitation: str = "designed",
                     rate: float | None = 1.0, home: NDArray[np.float64] | None = None,
                     effort_limits: str = "urdf", rate_hz: float = 1000.0,
                     gamma: float | None = None, friction: str = "viscous",
                     armature: bool = False) -> Scenario:
    """A scenario for any robot, with rules instead of per-robot numbers.

    * task: two sines per joint around the home posture (:func:`home_posture`),
      amplitudes 0.6 a and 0.4 a with a = min(0.4 rad, 0.15 x joint range), periods
      2.0 + 0.31 j s and 1.3 + 0.17 j s and phase 0.7 j for joint j; on a closed chain a is
      shrunk (x 0.7 at a time) until the motion stays where the tangent map |S| <=
      MAX_TRANSMISSION over 30 s (inside the workspace, away from its folds); the run starts
      at rest on q_d(0);
    * excitation: ``"designed"`` (default): from rest at home, the motion designed for the
      robot (:func:`designed_excitation`: a Fourier series of period tau_d maximising
      lambda_min(Q) within its limits) fades in over EXCITATION_FADE s and runs until
      EXCITATION_PHASE, then blends into the task over EXCITATION_BLEND s; ``"dither"``: the
      task plus DITHER_FRACTION of the designed motion (faded in) all along; ``"none"``: the
      task alone;
    * impedance: the paper's Case 1 per unit inertia, Md = diag M(home), Bd = 10 Md,
      Kd = 21 Md;
    * force: the shape of (38) at ``frame`` (default :func:`default_frame`), peak 10 % of the
      robot's weight, along J_frame(home) @ 1 (a direction the frame can move in);
    * CLIC: the paper's gains, k2 per unit inertia: k1 = 1, k2 = 2 Md (per joint), gamma = 2,
      k_p = 4, eps = 0.01; tau_d = 2 s (a window holds a period of the designed motion), T_e by
      the paper's rule with rho = 1e-6; ``rate`` [1/s]: k_p set at T_e from Q_e so that the
      parameter error decays at this rate (None: k_p = 4, the paper's); adaptive: K = k2;
    * ``gamma``: CLIC's learning rate (the adaptive baseline's Gamma is twice it, as the
      paper's 2 and 4); None (default): the paper's 2, lowered where the control rate
      ``rate_hz`` cannot carry it on this robot: the gradient adaptation and the robot close a
      loop of natural frequency sqrt(gamma lambda_max(M^-1 Y Y^T)) along the desired motion
      (with the force's reference acceleration, :func:`clic.sim.diagnosis.adaptation_load`),
      kept sampled at least SAMPLES_PER_PERIOD = 10 times per period
      (:func:`clic.sim.diagnosis.largest_learning_rate`; docs/robots.md lists what each robot gets);
      the composite term's rate is set by ``rate`` at T_e whatever gamma;
    * theta_hat(0) = the true base parameters scaled by 1.3 and 0.7 alternately;
    * ``home``: the posture all this is set around (default :func:`home_posture`; a posture of
      your own needs ``excitation="none"``);
    * ``effort_limits``: ``"urdf"`` (default): the divergence guard bounds the torque by the
      URDF's effort limits, and limits that gravity alone exceeds at the start are refused as
      placeholders (example-parallel-robots' five-bars declare ``effort="1"``);
      ``"ignore"``: the guard does not bound the torque (the limits are not the drives');
    * ``friction``, ``armature``: the joint terms of the controller's model (and the plant's),
      as :func:`~clic.model.description.load_robot` takes them: with ``"viscous+coulomb"`` or
      ``armature=True`` they are parameters, learnt, and the excitation is designed for them.

    Raises:
        UnknownNameError: for an unknown ``excitation`` or ``effort_limits``.
        InvalidGainError: for a ``home`` with an excitation other than ``"none"``.
        UrdfError: for effort limits below the gravity torque at the start (placeholders),
            naming the joint, both torques and the way out.

    """
    if excitation not in EXCITATIONS:
        raise UnknownNameError(f"excitation={excitation!r}: use one of {', '.join(EXCITATIONS)}")
    if effort_limits not in EFFORT_LIMITS:
        raise UnknownNameError(f"effort_limits={effort_limits!r}: use one of "
                               f"{', '.join(EFFORT_LIMITS)}")
    robot_kwargs: dict[str, Any] = {"locked_joints": locked_joints} if locked_joints else {}
    if friction != "viscous" or armature:
        robot_kwargs.update(friction=friction, armature=armature)
    robot = load_robot(robot_name, **robot_kwargs)
    n = robot.n
    frame = frame or default_frame(robot)
    robot.frame_id(frame)  # unknown frame: FrameNotFoundError listing the frames
    if home is None:
        home = home_posture(robot)
    elif excitation != "none":
        raise InvalidGainError("a home posture of your own goes with excitation='none' (the "
                               "designed excitation is made around home_posture)")
    else:
        home = as_vector("home", home, n)
    rng_ = np.where((robot.upper > robot.lower) & (robot.upper - robot.lower < 1e3),
                    robot.upper - robot.lower, 2 * np.pi)
    a = np.minimum(0.4, 0.15 * rng_)
    j = np.arange(n)
    def task_of(a: NDArray[np.float64]) -> SumOfSines:
        return SumOfSines(home, np.stack([0.6 * a, 0.4 * a], axis=1),
                          np.stack([2.0 + 0.31 * j, 1.3 + 0.17 * j], axis=1),
                          np.stack([0.7 * j, 0.7 * j + 1.0], axis=1))

    task = task_of(a)
    if robot.closures is not None:  # within the closure's workspace, away from its folds
        horizon = np.linspace(0.0, max(duration, 30.0), 3000)
        for _ in range(10):
            if max_transmission(robot.create_state(), task, horizon) <= MAX_TRANSMISSION:
                break
            a = 0.7 * a
            task = task_of(a)
    traj: Trajectory = task
    if excitation != "none":
        design = designed_excitation(robot).trajectory
        still = np.zeros((n, 1)), np.ones((n, 1)), np.zeros((n, 1))  # amplitude, period, phase
        if excitation == "designed":
            rest = SumOfSines(home, *still)
            traj = Phased(Phased(rest, design, 0.0, EXCITATION_FADE), task, EXCITATION_PHASE,
                          EXCITATION_BLEND)
        else:
            dither = SumOfSines(np.zeros(n), DITHER_FRACTION * design.amplitude, design.period,
                                design.phase)
            traj = Sum(task, Phased(SumOfSines(np.zeros(n), *still), dither, 0.0, EXCITATION_FADE))
    q0 = traj(0.0).q
    over = gravity_over_effort(robot, q0) if effort_limits == "urdf" else []
    if over:
        raise UrdfError(f"{robot.name}: {placeholder_message(over)}; give the real limits in "
                        "the URDF, or pass effort_limits='ignore' (clic-animate "
                        "--ignore-effort) to run without the divergence guard's torque bound")
    md = np.diag(robot.mass_matrix(home)).copy()
    imp = ImpedanceModel(md, 10.0 * md, 21.0 * md)
    mass = sum(float(robot.model.inertias[i].mass) for i in range(1, robot.model.njoints))
    J = robot.frame_jacobian(home, frame)[:3]
    direction = J @ np.ones(n)
    norm = float(np.linalg.norm(direction))
    direction = direction / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    force = ScaledPaperForce(direction, 0.1 * mass * 9.81)
    signs = np.where(np.arange(robot.base.rank) % 2 == 0, 1.3, 0.7)
    k2 = 2.0 * md
    dt = 1.0 / positive("rate_hz", rate_hz)
    horizon = max(duration, EXCITATION_PHASE + EXCITATION_BLEND + 2 * GENERIC_TAU_D)

    def torque(t: float, q: NDArray, dq: NDArray) -> NDArray:
        return robot.frame_jacobian(q, frame)[:3].T @ force(t)

    if gamma is None:
        gamma = min(PAPER_GAMMA, largest_learning_rate(adaptation_load(
            robot, np.eye(robot.base.rank), traj, imp, torque, horizon), dt))
    gamma = positive("gamma", gamma)
    gains: dict[str, dict[str, Any]] = {
        name: {"k2": k2, "tau_d": GENERIC_TAU_D, "te_rule": "first", "rho": 1e-6, "rate": rate,
               "gamma": gamma}
        for name in ("clic", "clic_no_beta", "clic_kp0")}
    gains["adaptive"] = {"K": k2, "Gamma": gamma * ADAPTIVE_GAMMA / PAPER_GAMMA}
    return Scenario(
        name=f"{robot.name}_generic", robot=robot_name, impedance=imp, trajectory=traj,
        force=force, frame=frame, q0=q0, dq0=np.zeros(n), duration=duration,
        theta_hat0=robot.theta * signs, parametrisation="base", gains=gains,
        robot_kwargs=robot_kwargs,
        task=None if excitation == "none" else task,
        guard=DEFAULT_GUARD if effort_limits == "urdf" else DivergenceGuard(torque_factor=None),
    )
