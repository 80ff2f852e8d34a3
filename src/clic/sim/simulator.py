"""The sampled-data closed loop: controller at a fixed rate, torque held, plant by RK4.

Each control tick k at t_k = k dt: the environment's force f_e(t, p, v) (:mod:`clic.world.environments`) at
the named frame gives tau_e = J(q)^T f_e; the sensors (:mod:`clic.world.sensors`) turn q, dq, f_e into
what the controller measures; the controller returns u_cmd, the drives apply u (delay, torque
and rate limits); and the plant's true dynamics M ddq + C dq + g + F = u + tau_e + tau_c
(tau_c: its Coulomb friction, :mod:`clic.world.plant`) are integrated by RK4 over the period
(``substeps`` RK4 steps) with u held and f_e evaluated at every stage from the stage's state.
By default the number of substeps is chosen from the plant at the start so that RK4 is stable
(:meth:`Simulator.stable_substeps`): a light link with URDF damping (xarm7's seventh joint,
d / m = 1.5e4 /s) or a stiff wall would otherwise make RK4 itself diverge at 1 ms.
The plant is the reduced closed-loop model (the passive joints solved at every stage), a
:class:`~clic.world.plant.Plant` that may differ from the controller's model (a payload attached at
the first tick at or after its ``t_on``). Pinocchio's constraint
dynamics of the tree is not used as the plant: at the five-bar's flat configuration (q1 = q2,
crossed by the paper's trajectory) the tree has an instantaneous extra degree of freedom and
the KKT solution leaves the parallelogram branch, which the real mechanism never does.

Ticks are processed in chunks of :data:`CHUNK_TICKS`: the log keeps every ``log_every``-th tick
(and the last), the metrics are accumulated on every tick (:mod:`clic.sim.metrics`), the
divergence guard (:mod:`clic.sim.guard`) checks every tick, and the compiled loop returns to Python
after each chunk (progress, Ctrl-C within a chunk's time, memory that does not grow with the
run). Whatever fails inside the loop (a controller, the plant, the guard) is one
:class:`~clic.errors.SimulationError` naming the time, on both backends.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control.base import Controller
from ..control.impedance import ImpedanceModel
from ..errors import (
    ClicError,
    InvalidArgumentError,
    InvalidGainError,
    SimulationError,
    SingularInertiaError,
)
from ..model.dynamics import Dynamics
from ..model.state import Robot, singular_inertia_message
from ..util.arguments import all_finite, as_vector, positive, whole
from ..world.drives import ActuatorChain, Actuators
from ..world.environments import (
    KERNEL_ENVIRONMENTS,
    LINEARISATION_DEPTH,
    Environment,
    as_environment,
)
from ..world.plant import Plant, PlantTruth
from ..world.profiles import ForceProfile
from ..world.sensors import MeasurementChain, Sensors
from ..world.stepped import SteppedPlant
from .backend import Backend, resolve
from .diagnosis import RK4_STEP, likely_cause
from .guard import DivergenceGuard, GuardBounds, ran_away
from .recording import CHUNK_TICKS, NON_FINITE_DESIRED, Recorder, check_force, check_run_size
from .result import REQUIRED, Result

__all__ = ["REQUIRED", "Result", "Simulator"]

#: the divergence guard every simulation uses unless told otherwise
DEFAULT_GUARD = DivergenceGuard()
#: the most RK4 steps per control period (beyond it the plant is not meant to be simulated)
MAX_SUBSTEPS = 1000
#: [m] the least penetration at which a Hunt-Crossley wall's stiffness is taken (it is zero at
#: the surface for an exponent above 1)
WALL_DEPTH = LINEARISATION_DEPTH


class Simulator:
    """Sampled-data closed loop of ``plant`` and ``controller``.

    Args:
        plant: the true robot: a :class:`~clic.model.state.Robot` (a separate instance from the
            controller's model), a :class:`~clic.world.plant.Plant` (payload, friction, ...),
            or a :class:`~clic.world.stepped.SteppedPlant` another engine steps
            (``clic.mujoco.MujocoPlant``: the loop is then the Python one, with the compiled
            controller tick).
        controller: the controller; its impedance defines the logged impedance error.
        impedance: target impedance (for the error (5)).
        force: the environment (:mod:`clic.world.environments`: a Wall, Spring, PrescribedForce or a sum),
            or a force profile f_e(t) [N] (world frame), or None.
        frame: frame where the force acts (required with ``force``).
        dt: [s] control period (default 1 ms).
        substeps: RK4 steps per control period (None, the default: as many as the plant
            needs, :meth:`stable_substeps`).
        torque_limit: [N m] optional symmetric limit on u (scalar or per joint, > 0); the
            same as ``actuators=Actuators(torque_limit=...)``.
        sensors: :class:`~clic.world.sensors.Sensors` (None: exact measurements).
        actuators: :class:`~clic.world.drives.Actuators` (None: u applied as commanded).
        backend: a name (``"auto"``, ``"native"``, ``"python"``) or a resolved
            :class:`~clic.sim.backend.Backend`: the plant's model per tick compiled or not, and
            the whole loop compiled when the controller is a
            :class:`~clic.control.native_clic.NativeCLIC` (and, for any other controller, the
            plant's forward dynamics); ``"python"`` runs the reference loop (:mod:`clic.native`).
        log_every: keep every k-th tick in the log (and the last); the metrics are computed on
            every tick regardless (default 1: every tick, ~330 bytes per tick on the five-bar).
        guard: the divergence guard (:class:`~clic.sim.guard.DivergenceGuard`), None to disable.

    """

    def __init__(self, plant: Robot | Plant | SteppedPlant, controller: Controller, impedance: ImpedanceModel,
                 force: ForceProfile | None = None, frame: str | None = None, dt: float = 1e-3,
                 substeps: int | None = None, torque_limit: ArrayLike | None = None,
                 backend: str | Backend = "auto", log_every: int = 1,
                 guard: DivergenceGuard | None = DEFAULT_GUARD, sensors: Sensors | None = None,
                 actuators: Actuators | None = None) -> None:
        #: the plant another engine steps (None: clic's own RK4 of true_plant)
        self.stepped: SteppedPlant | None = plant if isinstance(plant, SteppedPlant) else None
        self.true_plant = Plant.of(self.stepped.twin if self.stepped is not None
                                   else plant)  # type: ignore[arg-type]
        plant = self.true_plant.first
        self.plant, self.controller, self.impedance = plant, controller, impedance
        self.dt = positive("dt", dt)
        self._substeps = None if substeps is None else whole("substeps", substeps, 1,
                                                             MAX_SUBSTEPS)
        #: whether the RK4 steps per period were given (else chosen by stable_substeps)
        self.substeps_given = self._substeps is not None
        self.substeps = self._substeps or 1
        self.log_every = whole("log_every", log_every, 1)
        if force is not None and frame is None:
            raise InvalidArgumentError("a force profile needs the frame it acts on: pass frame=...")
        # unknown frame: FrameNotFoundError listing the frames
        self.frame_id = plant.frame_id(frame) if frame is not None else -1
        self.environment: Environment | None = as_environment(force)
        self.force, self.frame = force, frame
        if torque_limit is not None and actuators is not None and \
                actuators.torque_limit is not None:
            raise InvalidArgumentError("torque_limit is given twice (Simulator's and actuators'): "
                                   "give one")
        self.actuators = actuators or Actuators()
        if torque_limit is not None:
            self.actuators = Actuators(torque_limit, self.actuators.rate_limit,
                                       self.actuators.delay)
        self.torque_limit, self.rate_limit = self.actuators.limits(plant.effort_limit)
        self.sensors = sensors
        self.revolute = np.array([plant.model.joints[j].shortname().startswith("JointModelR")
                                  for j in _joint_ids(plant)], dtype=bool)
        self.guard = guard
        self.bounds: GuardBounds | None = guard.bounds(plant) if guard is not None else None
        self.backend = resolve(backend)
        #: the plant's model per tick, per phase (compiled or the Python states)
        self.phase_dynamics: list[Dynamics] = [self.backend.dynamics(r)
                                               for _, r in self.true_plant.phases]
        self._sensor_robot = plant.create_state()  # J(q_m) of the measured tau_e
        par, model = getattr(controller, "par", None), getattr(controller, "robot", None)
        #: the truth theta_hat is measured against: the plant's, phase by phase
        phases = len(self.true_plant.phases)
        self.truth = (self.true_plant.truth(model, par) if par is not None and model is not None
                      else PlantTruth(tuple(float(t) for t, _ in self.true_plant.phases),
                                      np.zeros((phases, 0)), (0.0,) * phases, ()))
        self._use(0)

    def switch_ticks(self) -> list[tuple[int, int]]:
        """[(first tick, phase index)] of the plant's phases.

        A change takes effect at the first tick at or after its time.
        """
        starts = [int(np.ceil(t / self.dt - 1e-9)) for t, _ in self.true_plant.phases]
        return [(k, i) for i, k in enumerate(starts)]

    def _use(self, phase: int) -> None:
        """Integrate with the plant of ``phase`` from now on."""
        self.phase = phase
        dyn = self.phase_dynamics[phase]
        self._fd, self._jac, self._jac_p = dyn.forward_dynamics, dyn.frame_jacobian3, dyn.frame_state

    @property
    def compiled_loop(self) -> bool:
        """Whether run() goes through the compiled loop (a compiled plant and a NativeCLIC)."""
        if self.stepped is not None:
            return False
        return self.backend.loop(self.controller, self.kernel_environment) == "native"

    @property
    def kernel_environment(self) -> bool:
        """Whether the kernel evaluates the environment (built from clic.world.environments's classes only).

        A user's own :class:`~clic.world.environments.Environment` subclass is evaluated by its ``force``
        method, so its runs take the Python loop (with the compiled plant and controller tick).
        """
        env = self.environment
        return env is None or all(type(part) in KERNEL_ENVIRONMENTS for part in env.parts)

    def plant_rates(self, q: NDArray[np.float64]) -> list[tuple[str, float, str]]:
        """What sets RK4's step at q, per phase of the plant: [(what, rate [1/s], kind)].

        ``kind`` is ``"decay"`` (a real eigenvalue: viscous and Coulomb friction, a wall's or a
        spring's damping) or ``"oscillation"`` (a frequency: a wall's or a spring's stiffness),
        each with the robot's inertia at q: eig(M^-1 D) for the joints' damping (the URDF's and
        the slope f_c / v_c of the Coulomb friction), sqrt(k' n^T J M^-1 J^T n) for a wall,
        k' its stiffness d f_n / d delta: k, or k e delta^(e - 1) for a Hunt-Crossley wall of
        exponent e at the frame's penetration at q (at least WALL_DEPTH).
        """
        out: list[tuple[str, float, str]] = []
        env = self.environment
        n = self.plant.n
        for start, robot in self.true_plant.phases:
            try:
                Minv = np.linalg.inv(robot.mass_matrix(q))
            except np.linalg.LinAlgError:  # a robot loaded with check_inertia=False
                raise SingularInertiaError(singular_inertia_message(q)) from None
            D = np.column_stack([robot.friction(q, e) for e in np.eye(n)])
            if self.true_plant.coulomb is not None:
                D = D + np.diag(self.true_plant.coulomb / self.true_plant.coulomb_velocity)
            lam = float(np.max(np.linalg.eigvals(Minv @ D).real)) if n else 0.0
            when = f" (from t={start:g} s)" if start > 0 else ""
            out.append((f"the joints' friction{when}", lam, "decay"))
            if env is None or self.frame_id < 0:
                continue
            J = robot.frame_jacobian(q, self.frame_id)[:3]
            G = J @ Minv @ J.T  # inverse mass at the frame
            for wall in env.walls:
                m_inv = float(wall.normal @ G @ wall.normal)
                e = wall.exponent if wall.law == "hunt_crossley" else 1.0
                depth = max(float(wall.penetration(robot.frame_position(q, self.frame_id))),
                            WALL_DEPTH)
                with np.errstate(over="ignore"):
                    local = wall.stiffness * e * float(np.power(depth, e - 1.0))
                unit = "N/m" if e == 1.0 else f"N/m^{e:g}"
                out.append((f"the wall's stiffness {wall.stiffness:.3g} {unit}{when}",
                            math.sqrt(max(local * m_inv, 0.0)), "oscillation"))
                if wall.law == "kelvin_voigt":
                    out.append((f"the wall's damping{when}", wall.damping * m_inv, "decay"))
            if env.spring_K.any():
                out.append((f"the springs' stiffness{when}", math.sqrt(max(
                    float(np.max(np.linalg.eigvals(G @ env.spring_K).real)), 0.0)), "oscillation"))
            if env.spring_D.any():
                out.append((f"the springs' damping{when}",
                            float(np.max(np.linalg.eigvals(G @ env.spring_D).real)), "decay"))
        return out

    def stable_substeps(self, q: NDArray[np.float64]) -> int:
        """RK4 steps per control period that keep the plant's integration stable from q.

        The largest rate of :meth:`plant_rates` times the step h = dt / substeps stays within
        RK4_STEP.

        Raises:
            InvalidGainError: if more than MAX_SUBSTEPS would be needed (the plant cannot be
                simulated at this rate: a wall of 1e300 N/m).

        """
        what, rate, _ = max(self.plant_rates(q), key=lambda r: r[1])
        need = self.dt * rate / RK4_STEP
        if not need <= MAX_SUBSTEPS:
            raise InvalidGainError(
                f"{what} gives the plant a rate of {rate:.3g} /s: RK4 would need {need:.3g} steps "
                f"per control period to stay stable, more than {MAX_SUBSTEPS}; check its value "
                "and units")
        return max(1, math.ceil(need))

    def interaction(self, t: float, q: NDArray, dq: NDArray, frame_needed: bool = False
                    ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """(tau_e = J^T f_e, f_e, p, v) at time t and state (q, dq).

        p [m] and v = J dq [m/s] are the force frame's position and velocity; they are computed
        when the environment depends on them or ``frame_needed`` (the logged ticks), else zero.
        """
        env = self.environment
        if env is None:
            zero = np.zeros(3)
            return np.zeros(self.plant.n), zero, zero, zero
        if frame_needed or env.state_dependent:
            J, p = self._jac_p(q, self.frame_id)
            v = J @ dq
        else:  # a force of time only: no frame position needed at the RK4 stages
            J, p = self._jac(q, self.frame_id), np.zeros(3)
            v = p
        f = np.asarray(env.force(t, p, v), dtype=float)
        check_force(f, (3,))
        return J.T @ f, f, p, v

    def _accel(self, t: float, q: NDArray, dq: NDArray, u: NDArray) -> NDArray[np.float64]:
        return self._fd(q, dq, u + self.interaction(t, q, dq)[0]
                        + self.true_plant.coulomb_torque(dq))

    def _rk4(self, t: float, q: NDArray, dq: NDArray, u: NDArray, h: float):  # type: ignore[no-untyped-def]
        a1 = self._accel(t, q, dq, u)
        q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
        a2 = self._accel(t + 0.5 * h, q2, v2, u)
        q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
        a3 = self._accel(t + 0.5 * h, q3, v3, u)
        q4, v4 = q + h * v3, dq + h * a3
        a4 = self._accel(t + h, q4, v4, u)
        return (q + h / 6 * (dq + 2 * v2 + 2 * v3 + v4),
                dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))

    def failure(self, t: float, why: str, diverged: bool = False) -> SimulationError:
        """The error of a run that failed at time t [s] (both backends word it so).

        ``diverged``: the state ran away (a non-finite state, the divergence guard): the error
        carries the likely cause, from the state and the inputs (:mod:`clic.sim.diagnosis`).
        """
        return SimulationError(why, time=t, controller=self.controller.name,
                               hint=self._diagnose(t) if diverged else None)

    def _diagnose(self, t: float, bound: str | None = None,
                  q: NDArray[np.float64] | None = None) -> str | None:
        """The likely cause of a divergence (:mod:`clic.sim.diagnosis`).

        None if the diagnosis itself fails (a singular M at the start, ...): the run's own error
        is what the user must get.
        """
        try:
            return likely_cause(self, self._q0, bound, t, q)
        except (ClicError, np.linalg.LinAlgError, ValueError, ArithmeticError):
            return None

    def check_guard(self, k0: int, q: NDArray, dq: NDArray, u: NDArray) -> None:
        """Raise if a row of ticks k0, k0 + 1, ... is outside the divergence guard's bounds."""
        if self.bounds is None:
            return
        hit = self.bounds.first_violation(q, dq, u)
        if hit is not None:
            k, why, bound, _ = hit
            t = (k0 + k) * self.dt
            raise SimulationError(why, time=t, controller=self.controller.name,
                                  hint=self._diagnose(t, bound, q[k]), verb="diverged")

    def run(self, q0: ArrayLike, dq0: ArrayLike, duration: float,
            progress: Callable[[float], None] | None = None) -> Result:
        """Simulate ``duration`` seconds from (q0, dq0); returns the logged :class:`Result`.

        Raises:
            SimulationError: if the loop diverges (the guard, a non-finite state or torque) or
                the plant or the controller's model fails (a posture outside the workspace).

        """
        n = self.plant.n
        q = as_vector("q0", q0, n).copy()
        dq = as_vector("dq0", dq0, n).copy()
        self._q0 = q.copy()
        self.substeps = self._substeps or self.stable_substeps(q)
        duration = positive("duration", duration)
        if self.stepped is not None:
            self.stepped.bind(self.environment, self.frame, self.dt, self.substeps)
            self.stepped.reset(q, dq)
        p = self.truth.theta.shape[1]
        # t, 13 n-vectors of the state, references and measurements, 4 of the telemetry, 12
        # numbers of the force frame, theta_hat, e_p and theta_plant, lambda_min and rearms
        ticks = check_run_size(duration, self.dt, self.log_every, 8 * (17 * n + 3 * p + 15))
        recorder = Recorder(ticks, self.log_every, (ticks - 1) * self.dt)
        wall = time.perf_counter()
        if self.compiled_loop:
            from .native_loop import run_native

            run_native(self, q, dq, ticks, recorder, progress)
        else:
            self._run_python(q, dq, ticks, recorder, progress)
        if progress is not None:
            progress(1.0)
        return self._result(recorder, duration, wall, ticks)

    def _run_python(self, q: NDArray, dq: NDArray, ticks: int, recorder: Recorder,
                    progress: Callable[[float], None] | None) -> None:
        ctrl, imp = self.controller, self.impedance
        h = self.dt / self.substeps
        n = self.plant.n
        u_prev: NDArray[np.float64] | None = None
        buffer: dict[str, list] = {}
        k0 = 0
        sensing = (MeasurementChain(self.sensors, self.dt, self.revolute)
                   if self.sensors is not None else None)
        drives = ActuatorChain(self.actuators.delay, self.torque_limit, self.rate_limit, self.dt)
        # what acted, for a controller that learns from it (a user's may not take it)
        report_applied = getattr(ctrl, "torque_applied", None)
        switches = dict(self.switch_ticks())
        stepped = self.stepped
        for k in range(ticks):
            t = k * self.dt
            if k in switches:
                self._use(switches[k])
            bad_input = False
            try:
                if stepped is not None:  # what the other engine's robot feels
                    seen = stepped.observe(t, u_prev)
                    tau_e, f_e, p, v = seen.tau_e, seen.f_e, seen.p, seen.v
                else:
                    tau_e, f_e, p, v = self.interaction(t, q, dq, frame_needed=True)
                if sensing is not None:
                    q_m, dq_m, f_m = sensing.measure(k, q, dq, f_e)
                    tau_m = (self._sensor_robot.frame_jacobian(q_m, self.frame_id)[:3].T @ f_m
                             if self.environment is not None else np.zeros(n))
                    q_c, dq_c, tau_c, f_c = sensing.delayed((q_m, dq_m, tau_m, f_m))
                else:
                    q_c, dq_c, tau_c, f_c = q, dq, tau_e, f_e
                if k == 0:
                    ctrl.reset(t, q_c, dq_c, tau_c)
                u_cmd = np.asarray(ctrl.step(t, q_c, dq_c, tau_c), dtype=float)
                d = getattr(ctrl, "desired", None)
                if d is not None and not all_finite(*(np.asarray(x, dtype=float) for x in d)):
                    bad_input = True  # the user's input, not a divergence: no diagnosis
                    raise SimulationError(NON_FINITE_DESIRED)
                if u_cmd.shape != (n,) or not np.all(np.isfinite(u_cmd)):
                    raise SimulationError(f"non-finite or misshaped torque {u_cmd}")
                u = drives.apply(u_cmd)
                if report_applied is not None:
                    report_applied(u)
                # the acceleration just before this torque update (u of the previous period
                # still held), so that e includes what the sample-and-hold costs
                if stepped is not None:
                    ddq = seen.ddq if u_prev is not None else stepped.observe(t, u).ddq
                else:
                    ddq = self._fd(q, dq, (u if u_prev is None else u_prev) + tau_e
                                   + self.true_plant.coulomb_torque(dq))
            except ClicError as exc:
                raise self.failure(t, str(exc), diverged=ran_away(exc) and not bad_input) from exc
            u_prev = u
            d = ctrl.desired
            row = {"t": t, "q": q.copy(), "dq": dq.copy(), "ddq": ddq, "u": u, "tau_e": tau_e,
                   "f_e": f_e, "q_d": d.q, "dq_d": d.dq, "ddq_d": d.ddq,
                   "e": imp.error(q, dq, ddq, d.q, d.dq, d.ddq, tau_e), **ctrl.telemetry,
                   "u_cmd": u_cmd, "q_meas": q_c, "dq_meas": dq_c, "f_e_meas": f_c,
                   "p_frame": p, "v_frame": v, "theta_plant": self.truth.theta[self.phase]}
            for key, value in row.items():
                buffer.setdefault(key, []).append(np.copy(value))
            self.check_guard(k, q[None], dq[None], u[None])
            if len(buffer["t"]) == CHUNK_TICKS or k == ticks - 1:
                recorder.add(k0, {key: np.asarray(v, dtype=float) for key, v in buffer.items()})
                buffer, k0 = {}, k + 1
            if k == ticks - 1:
                break
            try:
                if stepped is not None:
                    q, dq = stepped.step(t, u)
                for j in range(self.substeps if stepped is None else 0):
                    q, dq = self._rk4(t + j * h, q, dq, u, h)
            except ClicError as exc:
                raise self.failure(t, f"the plant failed during the period: {exc}",
                                   diverged=ran_away(exc)) from exc
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                raise self.failure(t, f"the state diverged (q={q})", diverged=True)
            if progress is not None and k % 200 == 0:
                progress(k / (ticks - 1))

    def _result(self, recorder: Recorder, duration: float, wall: float, ticks: int) -> Result:
        ctrl, imp = self.controller, self.impedance
        series = recorder.series()
        missing = [k for k in REQUIRED if k not in series]
        if missing:
            raise SimulationError(f"{ctrl.name} did not log {missing}")
        par = getattr(ctrl, "par", None)
        T_e = getattr(ctrl, "T_e", None)
        params = {"robot": self.plant.name, "controller": ctrl.name, "dt": self.dt,
                  "rate_hz": round(1.0 / self.dt), "substeps": self.substeps,
                  "duration": duration, "frame": self.frame, "T_e": T_e,
                  "impedance": {"Md": imp.md.tolist(), "Bd": imp.bd.tolist(), "Kd": imp.kd.tolist()},
                  "parameter_names": list(par.names) if par is not None else [],
                  # where each part ran (clic.sim.backend)
                  "backend": {"plant": (self.stepped.engine if self.stepped is not None
                                        else self.backend.name),
                              "controller": self.backend.part(ctrl),
                              "loop": "native" if self.compiled_loop else "python"},
                  "ticks": ticks, "log_every": self.log_every,
                  "metrics": recorder.metrics.result(T_e),
                  # which truth theta_rel_error (and the logged theta_plant) is measured against
                  "theta_truth": self.truth.describe(),
                  "unmodelled": list(self.truth.unmodelled),
                  "theta_model": (par.theta_true.tolist() if par is not None else []),
                  "rearm_times": list(getattr(ctrl, "rearm_times", [])),
                  "environment": repr(self.environment) if self.environment is not None else None,
                  "sensors": repr(self.sensors) if self.sensors is not None else None,
                  "actuators": repr(self.actuators), "plant_changes": repr(self.true_plant.changes),
                  "plant": (self.stepped.report() if self.stepped is not None
                            and hasattr(self.stepped, "report") else None),
                  "plant_events": self.true_plant.events,
                  "wall_time_s": time.perf_counter() - wall}
        return Result(series, np.array(series["theta_plant"][-1], dtype=float), params)


def _joint_ids(robot: Robot) -> list[int]:
    """Pinocchio joint ids of the independent joints."""
    return [robot.model.getJointId(name) for name in robot.joint_names]
