"""Scenarios: the paper's cases, the generic scenario, the contact scenarios, the factory.

The paper's Case 1 and Case 2 (section 4), the generic scenario of any robot, the contact and
payload scenarios by name (:func:`get`), and the controller factory.

Defaults of docs/design.md section 4: q(0) = dq(0) = 0, q_r(0) = q(0), 18 s, the force (38) at P,
theta_hat(0) = [0.6, 0.8, 1.0, 0.4, 0.4] for every model-based controller (in the paper's
5-parameter model), CLIC gains k1 = 1, k2 = 2, gamma = 2, k_p = 4, eps = 0.01, tau_d = 4 s,
alpha = 1; adaptive gain 2 and rate 4; sliding-mode gain 5, bound 1.08, boundary 0.01.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.optimize
from numpy.typing import NDArray

from .control.adaptive import AdaptiveImpedance
from .control.base import Controller, ImpedanceController
from .control.clic import CLIC
from .control.computed_torque import ComputedTorqueImpedance
from .control.excitation_design import MAX_TRANSMISSION, ExcitationDesign, design_excitation, max_transmission
from .control.impedance import ImpedanceModel
from .control.sliding_mode import RobustImpedance, SlidingModeImpedance
from .control.trajectory import PaperTrajectory, Phased, Sum, SumOfSines, Trajectory
from .errors import AssemblyError, InvalidGainError, UrdfError
from .model.description import Robot, load_robot
from .model.regressor import Parametrisation
from .native import use_native
from .sim.contact import implied_force
from .sim.diagnosis import adaptation_load, largest_learning_rate
from .sim.guard import DivergenceGuard, gravity_over_effort, placeholder_message
from .sim.simulator import DEFAULT_GUARD, Result, Simulator
from .util.arguments import as_vector, positive
from .world.environments import Wall
from .world.plant import Payload, Plant, PlantChanges
from .world.profiles import ForceProfile, PaperForce, ScaledPaperForce
from .world.sensors import Actuators, Sensors

__all__ = ["CONTROLLERS", "EXCITATIONS", "SCENARIOS", "Scenario", "controller_gains", "default_frame",
           "designed_excitation", "generic_scenario", "get", "home_posture", "inverse_kinematics",
           "make_controller", "paper_case", "realism", "run", "with_realism"]

#: controller names accepted everywhere (scripts, factory), with a one-line description
CONTROLLERS: dict[str, str] = {
    "clic": "CLIC, Eqs. (12), (13), (21)",
    "clic_no_beta": "CLIC without the encouragement term (beta = tau_e), Figs 3, 6",
    "clic_kp0": "CLIC with k_p = 0 (no composite learning: plain adaptation)",
    "adaptive": "adaptive impedance control [24, 25] (needs a real factorisation)",
    "smc": "sliding-mode impedance control [19], Eq. (39)",
    "robust": "robust impedance control [20] with the boundary layer, Eq. (42)",
    "robust_pure": "robust impedance control [20] without boundary layer, Eq. (41)",
    "ct": "computed-torque impedance control with the exact model (the ideal)",
}

PAPER_THETA_HAT0 = np.array([0.6, 0.8, 1.0, 0.4, 0.4])
#: the paper's learning rates: CLIC's gamma, the adaptive baseline's Gamma
PAPER_GAMMA, ADAPTIVE_GAMMA = 2.0, 4.0

#: the class that implements each controller (the CLIC variants: CLIC, or NativeCLIC compiled)
_CLASSES: dict[str, type] = {"clic": CLIC, "clic_no_beta": CLIC, "clic_kp0": CLIC,
                             "adaptive": AdaptiveImpedance, "smc": SlidingModeImpedance,
                             "robust": RobustImpedance, "robust_pure": RobustImpedance,
                             "ct": ComputedTorqueImpedance}
#: what each variant fixes itself (not a gain its user may set)
_FIXED = {"clic_no_beta": ("encourage",), "clic_kp0": ("k_p",), "robust_pure": ("boundary",)}


def controller_gains(name: str) -> tuple[str, ...]:
    """The gains (keyword overrides) controller ``name`` of :data:`CONTROLLERS` accepts.

    Raises:
        InvalidGainError: for an unknown name (lists the known ones).

    """
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise InvalidGainError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    if name.startswith("clic"):
        from .control.clic import CLICGains

        names = [f.name for f in dataclasses.fields(CLICGains)]
    else:
        shared = set(inspect.signature(ImpedanceController.__init__).parameters)
        names = [p for p in inspect.signature(_CLASSES[name].__init__).parameters
                 if p not in shared and p != "theta"]
    return tuple(p for p in names if p not in _FIXED.get(name, ()))


@dataclass
class Scenario:
    """Everything that defines a run, except the controller and the rate.

    Attributes:
        name: short name (``case1``, ``case2``, ...).
        robot: robot name or URDF path.
        impedance: target impedance.
        trajectory: desired motion.
        force: the environment (:mod:`clic.world.environments`) or a force profile f_e(t), at ``frame``.
        frame: frame of the interaction point.
        q0, dq0: initial state.
        duration: [s] simulated time.
        theta_hat0: initial estimate in the parametrisation (None: zeros).
        parametrisation: ``"paper"`` (the five-bar's 5 parameters) or ``"base"``.
        gains: per-controller keyword overrides, e.g. ``{"clic": {"rho": 0.02}}``.
        robot_kwargs: extra arguments of :func:`clic.load_robot` (locked joints).
        task: the task part of ``trajectory`` when an excitation is mixed in (None: the
            trajectory is the task), to measure what the excitation costs the task.
        sensors, actuators: :class:`~clic.world.sensors.Sensors`, :class:`~clic.world.sensors.Actuators`
            (None: ideal); changes: what the plant has that the model has not
            (:class:`~clic.world.plant.PlantChanges`, None: the plant is the URDF).
        guard: the divergence guard of its runs (:class:`~clic.sim.guard.DivergenceGuard`, None:
            none).

    """

    name: str
    robot: str
    impedance: ImpedanceModel
    trajectory: Trajectory
    force: ForceProfile | None
    frame: str | None
    q0: NDArray[np.float64]
    dq0: NDArray[np.float64]
    duration: float
    theta_hat0: NDArray[np.float64] | None = None
    parametrisation: str = "base"
    gains: dict[str, dict[str, Any]] = field(default_factory=dict)
    robot_kwargs: dict[str, Any] = field(default_factory=dict)
    task: Trajectory | None = None
    sensors: Sensors | None = None
    actuators: Actuators | None = None
    changes: PlantChanges | None = None
    guard: DivergenceGuard | None = DEFAULT_GUARD

    def load_robot(self) -> Robot:
        """A fresh robot instance (plant and controller each get their own)."""
        return load_robot(self.robot, **self.robot_kwargs)

    def make_parametrisation(self, robot: Robot) -> Parametrisation:
        """The controller's parametrisation on ``robot``."""
        if self.parametrisation == "paper":
            from .model.paper import paper_parametrisation

            return paper_parametrisation(robot)
        return robot.parametrisation()


def paper_case(case: int) -> Scenario:
    """The paper's Case 1 (Md = I, Bd = 10 I, Kd = 21 I) or Case 2 (Kd = 30 I)."""
    if case not in (1, 2):
        raise InvalidGainError(f"case={case!r}: the paper has Case 1 and Case 2")
    kd = 21.0 if case == 1 else 30.0
    return Scenario(
        name=f"case{case}", robot="five_bar", impedance=ImpedanceModel(1.0, 10.0, kd, n=2),
        trajectory=PaperTrajectory(), force=PaperForce(), frame="P",
        q0=np.zeros(2), dq0=np.zeros(2), duration=18.0, theta_hat0=PAPER_THETA_HAT0.copy(),
        parametrisation="paper",
    )


def make_controller(name: str, scenario: Scenario, robot: Robot, dt: float,
                    backend: str = "auto", **overrides: Any) -> Controller:
    """Build controller ``name`` of :data:`CONTROLLERS` for ``scenario`` on ``robot``.

    ``backend`` (``"auto"``, ``"native"``, ``"python"``, see :mod:`clic.native`) selects the
    compiled tick for the CLIC variants; the other controllers are Python with the compiled
    regressor.

    Raises:
        InvalidGainError: for an unknown name (lists the known ones).
        FactorisationError: for ``adaptive`` on an impedance without real factorisation.

    """
    accepted = controller_gains(name)
    unknown = sorted(set(overrides) - set(accepted))
    if unknown:
        raise InvalidGainError(f"{name} has no gain {', '.join(map(repr, unknown))}; its gains "
                               f"are {', '.join(accepted) or 'none'}")
    par = scenario.make_parametrisation(robot)
    args = (robot, scenario.impedance, scenario.trajectory, dt, par)
    kw: dict[str, Any] = {**scenario.gains.get(name, {}), **overrides}
    th0 = scenario.theta_hat0
    native = use_native(backend)
    clic_class: Callable[..., Controller] = CLIC
    if name.startswith("clic") and native:
        from .control.native_clic import NativeCLIC

        clic_class = NativeCLIC  # the same arguments and gains, the tick compiled
    factories: dict[str, Callable[[], Controller]] = {
        "clic": lambda: clic_class(*args, th0, **kw),
        "clic_no_beta": lambda: clic_class(*args, th0, encourage=False, **kw),
        "clic_kp0": lambda: clic_class(*args, th0, k_p=0.0, **kw),
        "adaptive": lambda: AdaptiveImpedance(*args, th0, **kw),
        "smc": lambda: SlidingModeImpedance(*args, th0, **kw),
        "robust": lambda: RobustImpedance(*args, th0, **kw),
        "robust_pure": lambda: RobustImpedance(*args, th0, boundary=0.0, **kw),
        "ct": lambda: ComputedTorqueImpedance(*args, **kw),
    }
    ctrl = factories[name]()
    if native and not name.startswith("clic") and isinstance(ctrl, ImpedanceController):
        from .model.native_robot import NativeRobot

        ctrl.use_compiled_model(NativeRobot(robot))  # the baselines: compiled regressor
    return ctrl


def run(scenario: Scenario, controller: str, rate_hz: float = 1000.0,
        duration: float | None = None, substeps: int | None = None,
        progress: Callable[[float], None] | None = None, backend: str = "auto",
        log_every: int = 1, **overrides: Any) -> Result:
    """Simulate ``scenario`` with ``controller`` at ``rate_hz``; returns the :class:`Result`.

    ``duration``: [s] simulated time (None: the scenario's). ``backend``: ``"auto"`` (compiled
    controller tick and closed loop when the kernel builds here), ``"native"`` or ``"python"``
    (the reference implementation), see :mod:`clic.native`. ``log_every``: keep every k-th
    tick in the log (the metrics use every tick), see :class:`~clic.sim.simulator.Simulator`.
    ``substeps``: RK4 steps per period (None: as many as the plant needs). ``overrides``:
    controller gains (``gamma=...``). A generic scenario's learning rate is set for the control
    rate it was built for (:func:`generic_scenario`'s ``rate_hz``): build it for the rate you
    run at.
    """
    rate_hz = positive("rate_hz", rate_hz)
    duration = scenario.duration if duration is None else positive("duration", duration)
    dt = 1.0 / rate_hz
    plant, model = Plant(scenario.load_robot(), scenario.changes), scenario.load_robot()
    ctrl = make_controller(controller, scenario, model, dt, backend, **overrides)
    sim = Simulator(plant, ctrl, scenario.impedance, scenario.force, scenario.frame, dt, substeps,
                    backend=backend, log_every=log_every, sensors=scenario.sensors,
                    actuators=scenario.actuators, guard=scenario.guard)
    result = sim.run(scenario.q0, scenario.dq0, duration, progress)
    result.params["scenario"] = scenario.name
    result.params["overrides"] = {k: v for k, v in overrides.items() if np.isscalar(v)}
    return result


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


def designed_excitation(robot: Robot, backend: str = "auto") -> ExcitationDesign:
    """The excitation designed for ``robot`` around its home posture (made once per process).

    :func:`clic.control.excitation_design.design_excitation` with period GENERIC_TAU_D and its default
    limits, seed and evaluation budget; the same robot gives the same design.
    """
    key = (str(robot.source.path), robot.locked_joints)
    if key not in _DESIGNS:
        _DESIGNS[key] = design_excitation(robot, home_posture(robot), period=GENERIC_TAU_D,
                                          backend=backend)
    return _DESIGNS[key]


#: what generic_scenario does with the URDF's effort limits (see its docstring)
EFFORT_LIMITS = ("urdf", "ignore")


def generic_scenario(robot_name: str, frame: str | None = None, duration: float = 5.0,
                     locked_joints: list[str] | None = None, excitation: str = "designed",
                     rate: float | None = 1.0, home: NDArray[np.float64] | None = None,
                     effort_limits: str = "urdf", rate_hz: float = 1000.0,
                     gamma: float | None = None) -> Scenario:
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
      (:func:`clic.sim.diagnosis.largest_learning_rate`; the README lists what each robot gets);
      the composite term's rate is set by ``rate`` at T_e whatever gamma;
    * theta_hat(0) = the true base parameters scaled by 1.3 and 0.7 alternately;
    * ``home``: the posture all this is set around (default :func:`home_posture`; a posture of
      your own needs ``excitation="none"``);
    * ``effort_limits``: ``"urdf"`` (default): the divergence guard bounds the torque by the
      URDF's effort limits, and limits that gravity alone exceeds at the start are refused as
      placeholders (example-parallel-robots' five-bars declare ``effort="1"``);
      ``"ignore"``: the guard does not bound the torque (the limits are not the drives').

    Raises:
        InvalidGainError: for an unknown ``excitation`` or ``effort_limits``.
        UrdfError: for effort limits below the gravity torque at the start (placeholders),
            naming the joint, both torques and the way out.

    """
    if excitation not in EXCITATIONS:
        raise InvalidGainError(f"excitation={excitation!r}: use one of {', '.join(EXCITATIONS)}")
    if effort_limits not in EFFORT_LIMITS:
        raise InvalidGainError(f"effort_limits={effort_limits!r}: use one of "
                               f"{', '.join(EFFORT_LIMITS)}")
    robot = load_robot(robot_name, locked_joints=locked_joints)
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
        robot_kwargs={"locked_joints": locked_joints} if locked_joints else {},
        task=None if excitation == "none" else task,
        guard=DEFAULT_GUARD if effort_limits == "urdf" else DivergenceGuard(torque_factor=None),
    )


# -- scenarios by name: the paper's, contact, payload (``--scenario NAME`` on the scripts) --
# Each holds its realism settings (environment, sensors, drives, plant changes) in one place;
# with_realism overrides them. The rules that place the walls and build the motions are in each
# factory's docstring; no number is tuned to a result.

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
                     tangent: NDArray, impedance: ImpedanceModel, stiffness: float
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


def panda_surface() -> Scenario:
    """Panda presses its tool on a compliant table (3e4 N/m, mu = 0.2) and slides along x.

    Home: Franka's "ready" posture PANDA_READY (tool pointing down); the generic scenario's
    rules (:func:`generic_scenario`) at that posture: Md = diag M(home), Bd = 10 Md,
    Kd = 21 Md, k2 = 2 Md, its theta_hat(0) and CLIC gains with the paper's gamma = 2 (the
    figures of this scenario are measured with it); the table's normal +z, START_GAP
    below the tool; the desired motion of :func:`_press_and_slide`; the drives limited to the
    URDF effort; 10 s. (libfranka's rate limit, ``--rate-limit 1000``, is not on by default:
    CLIC's commanded torque at the paper's gains moves faster than 1 N m/ms in the first
    0.2 s and the lagging drive destabilises joint 7. Sensor effects do the same: a 200 Hz
    force filter alone, differentiated encoders or 0.1 N of force noise make the contact loop
    through the wrist's small joint inertias (diag M = 0.0067 kg m^2 on joint 7, the target Md)
    diverge within 0.5 s, for CLIC with or without beta: a joint-space target impedance with
    per-joint inertia is a poor model of a tool on a stiff table, and a Cartesian one is not in
    clic yet.)
    """
    sc = generic_scenario("panda", duration=10.0, excitation="none", home=PANDA_READY,
                          gamma=PAPER_GAMMA)
    wall, traj, q0, _ = _press_and_slide(sc.load_robot(), sc.frame or "panda_hand_tcp",
                                         PANDA_READY, np.array([0.0, 0.0, 1.0]),
                                         np.array([1.0, 0.0, 0.0]), sc.impedance, 3e4)
    return dataclasses.replace(sc, name="panda_surface", trajectory=traj, force=wall, q0=q0,
                               task=None, actuators=Actuators("urdf"))


#: [kg], [m], [kg m^2] the unknown payload of panda_payload: a 10 cm aluminium-like cube, 5 cm
#: below the flange's tool point
PAYLOAD_MASS, PAYLOAD_COM, PAYLOAD_T_ON = 1.5, (0.0, 0.0, 0.05), 5.0


def panda_payload() -> Scenario:
    """Panda takes an unknown 1.5 kg payload at t = 5 s while it moves.

    The generic scenario (impedance, gains with the paper's gamma = 2, as the re-learning table
    is measured, force, theta_hat(0)), with the designed excitation
    kept all along (it fades in from rest over EXCITATION_FADE, then repeats with period
    tau_d): learning before the change and re-learning after it see the same motion. The
    payload: PAYLOAD_MASS at PAYLOAD_COM in the tool frame, inertia of a 10 cm cube; 15 s.
    """
    sc = generic_scenario("panda", duration=15.0, excitation="designed", gamma=PAPER_GAMMA)
    robot = load_robot("panda")
    n = robot.n
    home = home_posture(robot)
    rest = SumOfSines(home, np.zeros((n, 1)), np.ones((n, 1)), np.zeros((n, 1)))
    traj = Phased(rest, designed_excitation(robot).trajectory, 0.0, EXCITATION_FADE)
    side = 0.1
    inertia = np.full(3, PAYLOAD_MASS * side**2 / 6)
    payload = Payload(PAYLOAD_MASS, sc.frame or "panda_hand_tcp", PAYLOAD_COM, inertia,
                      t_on=PAYLOAD_T_ON)
    return dataclasses.replace(sc, name="panda_payload", trajectory=traj, q0=traj(0.0).q,
                               task=None, changes=PlantChanges(payload=payload))


#: name -> factory of every scenario :func:`get` knows
SCENARIOS: dict[str, Callable[[], Scenario]] = {
    "paper1": lambda: dataclasses.replace(paper_case(1), name="paper1"),
    "paper2": lambda: dataclasses.replace(paper_case(2), name="paper2"),
    "five_bar_wall": five_bar_wall,
    "panda_surface": panda_surface,
    "panda_payload": panda_payload,
}


def get(name: str) -> Scenario:
    """The scenario called ``name`` (one of :data:`SCENARIOS`), with its own settings.

    The names: ``paper1``, ``paper2``, ``five_bar_wall``, ``panda_surface``, ``panda_payload``.

    Raises:
        InvalidGainError: for an unknown name (lists the known ones).

    """
    if not isinstance(name, str) or name not in SCENARIOS:
        raise InvalidGainError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    return SCENARIOS[name]()


def realism(level: float, seed: int = 0) -> Sensors:
    """Sensors of a typical torque-controlled arm, their noise scaled by ``level`` (0: exact).

    At level 1: 2^18 counts/rev encoders with 1e-5 rad noise, velocity from the differentiated
    encoders through a 100 Hz first-order filter, a force sensor with 0.1 N noise and a
    200 Hz cutoff (orders of magnitude of an arm's joint encoders and a 6-axis F/T sensor).
    """
    level = positive("the noise level", level, allow_zero=True)
    if level == 0:
        return Sensors(seed=seed)
    return Sensors(encoder_counts=2**18, q_noise=1e-5 * level, velocity_cutoff=100.0,
                   force_noise=0.1 * level, force_cutoff=200.0, seed=seed)


def with_realism(scenario: Scenario, *, noise: float | None = None, delay: int | None = None,
                 command_delay: int | None = None, torque_limit: object = None,
                 rate_limit: float | None = None, seed: int | None = None,
                 coulomb: float | None = None) -> Scenario:
    """``scenario`` with some realism settings replaced (None: keep the scenario's).

    ``noise``: a :func:`realism` level; ``delay`` / ``command_delay``: ticks;
    ``torque_limit``: ``"urdf"``, a number, or ``"none"``; ``rate_limit``: [N m/s];
    ``seed``: the sensors' seed; ``coulomb``: [N m] Coulomb friction on every joint of the plant.
    """
    sens = scenario.sensors
    if noise is not None:
        sens = realism(noise, sens.seed if sens is not None else 0)
    if delay is not None:
        sens = dataclasses.replace(sens or Sensors(), delay=delay)
    if seed is not None:
        sens = dataclasses.replace(sens or Sensors(), seed=seed)
    act = scenario.actuators or Actuators()
    if torque_limit is not None:
        act = dataclasses.replace(act, torque_limit=None if torque_limit == "none" else torque_limit)
    if rate_limit is not None:
        act = dataclasses.replace(act, rate_limit=rate_limit)
    if command_delay is not None:
        act = dataclasses.replace(act, delay=command_delay)
    changes = scenario.changes
    if coulomb is not None:
        changes = dataclasses.replace(changes or PlantChanges(), coulomb=coulomb)
    return dataclasses.replace(scenario, sensors=sens, actuators=act, changes=changes)
