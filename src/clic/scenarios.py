"""Scenarios: the paper's Case 1 and Case 2 (section 4), and the controller factory.

Defaults of docs/design.md section 4: q(0) = dq(0) = 0, q_r(0) = q(0), 18 s, the force (38) at P,
theta_hat(0) = [0.6, 0.8, 1.0, 0.4, 0.4] for every model-based controller (in the paper's
5-parameter model), CLIC gains k1 = 1, k2 = 2, gamma = 2, k_p = 4, eps = 0.01, tau_d = 4 s,
alpha = 1; adaptive gain 2 and rate 4; sliding-mode gain 5, bound 1.08, boundary 0.01.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .controllers import (
    CLIC,
    AdaptiveImpedance,
    ComputedTorqueImpedance,
    Controller,
    ImpedanceController,
    RobustImpedance,
    SlidingModeImpedance,
)
from .errors import InvalidGainError
from .excitation_design import MAX_TRANSMISSION, ExcitationDesign, design_excitation, max_transmission
from .forces import ForceProfile, PaperForce, ScaledPaperForce
from .impedance import ImpedanceModel
from .model import Robot, load_robot
from .native import use_native
from .regressor import Parametrisation
from .sim import Result, Simulator
from .trajectory import PaperTrajectory, Phased, Sum, SumOfSines, Trajectory
from .validation import positive

__all__ = ["CONTROLLERS", "EXCITATIONS", "Scenario", "default_frame", "designed_excitation",
           "generic_scenario", "home_posture",
           "make_controller", "paper_case", "run"]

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


@dataclass
class Scenario:
    """Everything that defines a run, except the controller and the rate.

    Attributes:
        name: short name (``case1``, ``case2``, ...).
        robot: robot name or URDF path.
        impedance: target impedance.
        trajectory: desired motion.
        force: interaction force profile, applied at ``frame``.
        frame: frame of the interaction point.
        q0, dq0: initial state.
        duration: [s] simulated time.
        theta_hat0: initial estimate in the parametrisation (None: zeros).
        parametrisation: ``"paper"`` (the five-bar's 5 parameters) or ``"base"``.
        gains: per-controller keyword overrides, e.g. ``{"clic": {"rho": 0.02}}``.
        robot_kwargs: extra arguments of :func:`clic.load_robot` (locked joints).
        task: the task part of ``trajectory`` when an excitation is mixed in (None: the
            trajectory is the task), to measure what the excitation costs the task.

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

    def load_robot(self) -> Robot:
        """A fresh robot instance (plant and controller each get their own)."""
        return load_robot(self.robot, **self.robot_kwargs)

    def make_parametrisation(self, robot: Robot) -> Parametrisation:
        """The controller's parametrisation on ``robot``."""
        if self.parametrisation == "paper":
            from .paper import paper_parametrisation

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
    if name not in CONTROLLERS:
        raise InvalidGainError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    par = scenario.make_parametrisation(robot)
    args = (robot, scenario.impedance, scenario.trajectory, dt, par)
    kw: dict[str, Any] = {**scenario.gains.get(name, {}), **overrides}
    th0 = scenario.theta_hat0
    native = use_native(backend)
    clic_class: Callable[..., Controller] = CLIC
    if name.startswith("clic") and native:
        from .native.controller import NativeCLIC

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
        from .native.robot import NativeRobot

        ctrl.use_compiled_model(NativeRobot(robot))  # the baselines: compiled regressor
    return ctrl


def run(scenario: Scenario, controller: str, rate_hz: float = 1000.0,
        duration: float | None = None, substeps: int = 1,
        progress: Callable[[float], None] | None = None, backend: str = "auto",
        log_every: int = 1, **overrides: Any) -> Result:
    """Simulate ``scenario`` with ``controller`` at ``rate_hz``; returns the :class:`Result`.

    ``duration``: [s] simulated time (None: the scenario's). ``backend``: ``"auto"`` (compiled
    controller tick and closed loop when the kernel builds here), ``"native"`` or ``"python"``
    (the reference implementation), see :mod:`clic.native`. ``log_every``: keep every k-th
    tick in the log (the metrics use every tick), see :class:`~clic.sim.Simulator`.
    ``overrides``: controller gains (``gamma=...``).
    """
    rate_hz = positive("rate_hz", rate_hz)
    duration = scenario.duration if duration is None else positive("duration", duration)
    dt = 1.0 / rate_hz
    plant, model = scenario.load_robot(), scenario.load_robot()
    ctrl = make_controller(controller, scenario, model, dt, backend, **overrides)
    sim = Simulator(plant, ctrl, scenario.impedance, scenario.force, scenario.frame, dt, substeps,
                    backend=backend, log_every=log_every)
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

    :func:`clic.excitation_design.design_excitation` with period GENERIC_TAU_D and its default
    limits, seed and evaluation budget; the same robot gives the same design.
    """
    key = (str(robot.source.path), robot.locked_joints)
    if key not in _DESIGNS:
        _DESIGNS[key] = design_excitation(robot, home_posture(robot), period=GENERIC_TAU_D,
                                          backend=backend)
    return _DESIGNS[key]


def generic_scenario(robot_name: str, frame: str | None = None, duration: float = 5.0,
                     locked_joints: list[str] | None = None, excitation: str = "designed",
                     rate: float | None = 1.0) -> Scenario:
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
    * theta_hat(0) = the true base parameters scaled by 1.3 and 0.7 alternately.

    Raises:
        InvalidGainError: for an unknown ``excitation``.

    """
    if excitation not in EXCITATIONS:
        raise InvalidGainError(f"excitation={excitation!r}: use one of {', '.join(EXCITATIONS)}")
    robot = load_robot(robot_name, locked_joints=locked_joints)
    n = robot.n
    frame = frame or default_frame(robot)
    robot.frame_id(frame)  # unknown frame: FrameNotFoundError listing the frames
    home = home_posture(robot)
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
    gains: dict[str, dict[str, Any]] = {
        name: {"k2": k2, "tau_d": GENERIC_TAU_D, "te_rule": "first", "rho": 1e-6, "rate": rate}
        for name in ("clic", "clic_no_beta", "clic_kp0")}
    gains["adaptive"] = {"K": k2}
    return Scenario(
        name=f"{robot.name}_generic", robot=robot_name, impedance=imp, trajectory=traj,
        force=force, frame=frame, q0=traj(0.0).q, dq0=np.zeros(n), duration=duration,
        theta_hat0=robot.theta * signs, parametrisation="base", gains=gains,
        robot_kwargs={"locked_joints": locked_joints} if locked_joints else {},
        task=None if excitation == "none" else task,
    )
