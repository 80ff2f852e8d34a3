"""Why a closed loop diverged: the likely cause, found from the state and the inputs.

When the divergence guard (:mod:`clic.sim.guard`) stops a run, :func:`likely_cause` looks at what
the run was given and says which of these explains it, first match wins, with the way out:

1. the URDF's effort limits look like placeholders: the guard stopped a torque, and gravity
   alone at the start needs more than some joint's effort limit;
2. the run starts outside a joint's position limits;
3. the force frame starts inside a wall (an interpenetration: the wall pushes k delta at once);
4. a plant too stiff for the integration step (substeps given by hand): a rate of
   :meth:`clic.sim.simulator.Simulator.plant_rates` (the joints' damping over their inertia, a wall's
   natural frequency sqrt(k / m_n) with m_n the robot's mass at the frame along the normal,
   ...) times h = dt / substeps beyond RK4's stability limit (RK4_DECAY on a real decay,
   RK4_LIMIT on an oscillation);
5. sensor noise that alone drives the joints: the torque it injects through the controller
   (J^T sigma_f from the force sensor, k sigma_dq from the velocity, the differentiated
   encoders' noise amplified by 1/dt) beyond a joint's effort limit, or moving the joint by
   more than NOISE_STEP rad in one period (dt^2 tau / m);
5b. a target impedance whose own response leaves the joint's limits: the reference q_r of
   Eq. (6), Md (ddq_r - ddq_d) + Bd (dq_r - dq_d) + Kd (q_r - q_d) = tau_e, driven by the
   force the world prescribes along q_d (a light joint with Md = its inertia moves radians
   under a newton at the tool), asks a joint for more than its URDF velocity limit or a
   position outside its URDF position limits (the controller then drives it there);
6. a control rate too low for the gains: the sampled-data bound of the stiffest joint,
   dt k / m, with k the controller's velocity feedback gain and m = 1 / (M(q0)^-1)_jj the
   joint's effective inertia with the others free. For m dv/dt = -k v sampled with the torque
   held, v_{k+1} = (1 - dt k / m) v_k: the loop overshoots every period beyond 1 and diverges
   beyond 2; RATE_LIMIT is where it is named the cause;
7. a learning rate too high for the rate: the gradient adaptation theta_hat' = gamma Y^T e2
   and the robot close a loop whose natural frequency is omega = sqrt(gamma lambda_max(M^-1
   Y Y^T)) (:func:`adaptation_load`, along the desired motion up to the failure, with the
   reference acceleration the force asks of the target impedance); beyond omega dt =
   2 pi / SAMPLES_PER_PERIOD the loop is sampled fewer than SAMPLES_PER_PERIOD times per
   period, the usual margin of a sampled-data design.

None of them: the hint says so, with the figures it checked.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..control.impedance import ImpedanceModel
from ..control.trajectory import Trajectory, sample
from ..model.state import Robot
from ..world.environments import Environment
from ..world.sensors import Sensors
from .guard import GuardBounds, gravity_over_effort, known, limited, placeholder_message


class Diagnosed(Protocol):
    """What the diagnosis reads of the simulator that diverged (clic.sim.simulator.Simulator)."""

    bounds: GuardBounds | None
    plant: Robot
    controller: Any
    environment: Environment | None
    sensors: Sensors | None
    revolute: NDArray[np.bool_]
    frame_id: int
    dt: float
    substeps: int

    def plant_rates(self, q: NDArray[np.float64]) -> list[tuple[str, float, str]]:
        """What sets RK4's step at q."""



__all__ = ["NOISE_STEP", "RATE_LIMIT", "RK4_DECAY", "RK4_LIMIT", "RK4_STEP", "SAMPLES_PER_PERIOD",
           "adaptation_load", "largest_learning_rate", "likely_cause"]

#: dt k / m above which the rate is named the cause (the loop overshoots every period)
RATE_LIMIT = 1.0
#: omega h of RK4's stability limit on an undamped oscillator (2 sqrt 2)
RK4_LIMIT = 2.0 * math.sqrt(2.0)
#: lambda h of RK4's stability limit on a real decay y' = -lambda y
RK4_DECAY = 2.785
#: rate x h an RK4 step of the plant is given (within both limits; the margin keeps it
#: accurate too): what clic.sim.simulator.Simulator.stable_substeps chooses and the diagnosis advises
RK4_STEP = 2.0
#: [rad] a joint moved this much in one period by noise alone is driven by the noise
NOISE_STEP = 1e-3
#: samples per period of a loop's natural frequency that a sampled-data design keeps at least
SAMPLES_PER_PERIOD = 10
#: instants of the desired motion at which :func:`adaptation_load` is evaluated
LOAD_SAMPLES = 60


def adaptation_load(robot: Robot, T: NDArray[np.float64], trajectory: Trajectory,
                    impedance: ImpedanceModel,
                    torque: Callable[[float, NDArray[np.float64], NDArray[np.float64]], NDArray],
                    horizon: float) -> float:
    """[1/s^2] max of lambda_max(M^-1 Y Y^T) along the desired motion over [0, horizon] s.

    Y = Y_b(q_d, dq_d, ddq_d + Md^-1 tau_e, dq_d) T is the regressor the adaptation sees
    (in the parametrisation theta_b = T theta'), with the reference acceleration the target
    impedance takes from the interaction torque ``torque(t, q, dq)``. The gradient adaptation
    at learning rate gamma closes a loop of natural frequency sqrt(gamma x this) with the
    robot (module docstring, item 7).
    """
    times = np.linspace(0.0, max(horizon, 0.0), LOAD_SAMPLES)
    d = sample(trajectory, times)
    worst = 0.0
    for t, q, dq, ddq in zip(times, d.q, d.dq, d.ddq, strict=True):
        ddq_r = ddq + np.asarray(torque(float(t), q, dq), dtype=float) / impedance.md
        Y = robot.regressor(q, dq, ddq_r, dq) @ T
        load = np.linalg.eigvals(np.linalg.solve(robot.mass_matrix(q), Y @ Y.T)).real
        worst = max(worst, float(np.max(load)))
    return worst


def largest_learning_rate(load: float, dt: float) -> float:
    """The gamma at which the adaptation loop of ``load`` is sampled SAMPLES_PER_PERIOD times."""
    omega = 2 * math.pi / (SAMPLES_PER_PERIOD * dt)
    return omega**2 / load if load > 0 else math.inf


def _effective_inertia(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """1 / (M^-1)_jj: each joint's inertia with the other joints free."""
    return 1.0 / np.diag(np.linalg.inv(M))


def likely_cause(sim: Diagnosed, q0: NDArray[np.float64], bound: str | None = None,
                 t: float = 0.0, q: NDArray[np.float64] | None = None) -> str:
    """The likely cause of a divergence of ``sim`` started at ``q0`` (module docstring).

    ``bound``: the guard's bound that was crossed (``"torque"``, ...), if it was the guard;
    ``t`` [s]: when the run diverged; ``q``: the posture then, if it is finite (the plant's
    stiffness at a contact is checked there too).
    """
    plant, ctrl = sim.plant, sim.controller
    names = plant.joint_names
    if bound == "torque":
        over = gravity_over_effort(plant, q0)
        if over:
            return (f"{placeholder_message(over)}; give the real limits in the URDF, or run "
                    "without the guard's torque bound (guard=DivergenceGuard(torque_factor=None))")
    lo, hi = plant.lower, plant.upper
    outside = limited(lo, hi) & ((q0 < lo) | (q0 > hi))
    if outside.any():
        j = int(np.flatnonzero(outside)[0])
        return (f"the run starts outside the limits of joint {names[j]}: q0 = {q0[j]:.4g} is not "
                f"in [{lo[j]:.4g}, {hi[j]:.4g}]; start inside them")
    env = sim.environment
    frame = sim.frame_id
    if env is not None and env.walls:
        p0 = plant.frame_position(q0, frame)
        for wall in env.walls:
            delta = float(wall.penetration(p0))
            if delta > 0.0:
                with np.errstate(over="ignore"):
                    push = wall.stiffness * float(np.power(delta, wall.exponent))
                size = f"{push:.3g} N" if math.isfinite(push) else "beyond double precision"
                return (f"the force frame starts {delta:.3g} m inside a wall, which pushes "
                        f"{size} at once; start outside it (move the wall's point, or the "
                        "start posture)")
    h = sim.dt / sim.substeps
    postures = [q0] if q is None or not np.all(np.isfinite(q)) else [q0, q]
    for what, rate, kind in (r for posture in postures for r in sim.plant_rates(posture)):
        limit = RK4_DECAY if kind == "decay" else RK4_LIMIT
        if rate * h > limit:
            need = math.ceil(rate * sim.dt / RK4_STEP)
            return (f"{what} gives the plant a rate of {rate:.3g} /s, beyond RK4's stability "
                    f"with steps of {h:.3g} s (rate x h = {rate * h:.3g} > {limit:.3g}): use "
                    f"substeps={need}" + (", or leave substeps=None to have them chosen"
                                          if getattr(sim, "substeps_given", False) else ""))
    M = plant.mass_matrix(q0)
    m_eff = _effective_inertia(M)
    gain = ctrl.feedback_gain(q0) if hasattr(ctrl, "feedback_gain") else None
    noise = _noise_torque(sim, q0, gain)
    if noise is not None:
        eff = plant.effort_limit
        step = sim.dt**2 * noise / m_eff
        has = known(eff)
        j = int(np.argmax(np.where(has, noise / np.where(has, eff, 1.0), step / NOISE_STEP)))
        if (has[j] and noise[j] > eff[j]) or step[j] > NOISE_STEP:
            return (f"the sensors' noise alone drives the joints: it reaches joint {names[j]} "
                    f"through the controller as about {noise[j]:.3g} N m per tick"
                    + (f", more than its effort limit {eff[j]:g} N m" if has[j] else
                       f", which moves it {step[j]:.3g} rad in one period")
                    + "; lower the noise (clic.world.sensors.Sensors) or filter the measurements")
    asked = _reference_excursion(sim, q0, t)
    if asked is not None:
        return asked
    if gain is not None:
        ratio = sim.dt * np.asarray(gain, dtype=float) / m_eff
        j = int(np.argmax(ratio))
        if ratio[j] > RATE_LIMIT:
            rate = float(gain[j] / m_eff[j]) / RATE_LIMIT
            return (f"the control rate {1 / sim.dt:g} Hz is too low for the gains: dt k / m = "
                    f"{ratio[j]:.3g} on joint {names[j]} (k = {gain[j]:.3g} N m s/rad, m = "
                    f"{m_eff[j]:.3g} kg m^2 its effective inertia; the sampled loop overshoots "
                    f"beyond 1 and diverges beyond 2): raise the rate to at least {rate:.3g} Hz "
                    "or lower the gain")
        checked = f"dt k / m = {ratio[j]:.3g} on joint {names[j]} is inside the sampled-data bound"
    else:
        checked = f"{ctrl.name} does not report its feedback gains"
    gamma = getattr(ctrl, "learning_rate", None)
    par, trajectory = getattr(ctrl, "par", None), getattr(ctrl, "trajectory", None)
    if gamma and par is not None and trajectory is not None:
        def torque(tk: float, qk: NDArray, dqk: NDArray) -> NDArray:
            # what the world prescribes in time (a contact's force depends on the motion that
            # happens, not on the desired one)
            if env is None:
                return np.zeros(plant.n)
            J = plant.frame_jacobian(qk, frame)[:3]
            return J.T @ env.time_part(np.array([tk]))[0]

        load = adaptation_load(ctrl.robot, par.T, trajectory, ctrl.impedance, torque, t)
        omega = math.sqrt(gamma * load)
        if omega * sim.dt > 2 * math.pi / SAMPLES_PER_PERIOD:
            return (f"the learning rate {gamma:g} is too high for {1 / sim.dt:g} Hz on this robot: "
                    f"the adaptation and the robot close a loop of {omega:.3g} rad/s (gamma "
                    f"lambda_max(M^-1 Y Y^T) along the motion), sampled "
                    f"{2 * math.pi / (omega * sim.dt):.2g} times per period, fewer than "
                    f"{SAMPLES_PER_PERIOD}: lower gamma to at most "
                    f"{largest_learning_rate(load, sim.dt):.3g}, or raise the rate")
        checked += (f", and the adaptation's loop ({omega:.3g} rad/s) is sampled "
                    f"{2 * math.pi / (omega * sim.dt):.2g} times per period")
    sensing = "the sensors are exact" if sim.sensors is None else "the sensors' noise is small"
    walls = " and outside every wall" if env is not None and env.walls else ""
    return (f"no cause found in the inputs (the start is inside the limits{walls}, {sensing}, "
            f"{checked}); the guard (clic.sim.guard.DivergenceGuard) can be relaxed, or disabled "
            "with guard=None")


#: the most control periods of the reference :func:`_reference_excursion` replays
REFERENCE_TICKS = 20_000


def _reference_excursion(sim: Diagnosed, q0: NDArray[np.float64], t: float) -> str | None:
    """Item 5b: where the target impedance's own reference leaves the guard's bounds, or None."""
    ctrl, bounds, env = sim.controller, getattr(sim, "bounds", None), sim.environment
    trajectory, impedance = getattr(ctrl, "trajectory", None), getattr(ctrl, "impedance", None)
    if bounds is None or trajectory is None or impedance is None or env is None:
        return None
    from ..control.impedance import ReferenceGenerator

    ticks = int(min(t / sim.dt, REFERENCE_TICKS)) + 1
    times = np.arange(ticks) * sim.dt
    d = sample(trajectory, times)
    forces = env.time_part(times)
    ref = ReferenceGenerator(impedance, sim.dt)
    plant = sim.plant
    velocity = np.nan_to_num(bounds.velocity, nan=np.inf)
    ranged = limited(bounds.lower, bounds.upper)
    worst: tuple[float, int, int, float, NDArray] | None = None  # (excess, joint, tick, value, tau)
    for k in range(ticks):
        tau = plant.frame_jacobian(d.q[k], sim.frame_id)[:3].T @ forces[k]
        xi = impedance.xi(d.q[k], d.dq[k], d.ddq[k], tau)
        if k == 0:
            ref.reset(q0, np.zeros(plant.n), xi)
        else:
            ref.advance(xi)
        speed = np.abs(ref.dq_r) / velocity  # > 1: beyond the velocity limit
        j = int(np.argmax(speed))
        if speed[j] > 1 and (worst is None or speed[j] > worst[0]):
            worst = (float(speed[j]), j, k, float(ref.dq_r[j]), tau)
        away = ranged & ((ref.q_r < bounds.lower) | (ref.q_r > bounds.upper))
        if away.any() and worst is None:
            j = int(np.argmax(away))
            return (f"the target impedance itself asks joint {plant.joint_names[j]} for a position "
                    f"of {ref.q_r[j]:.4g}, outside its limits [{bounds.lower[j]:.4g}, "
                    f"{bounds.upper[j]:.4g}], at t={times[k]:.4f} s: {_impedance_way(impedance, j, tau)}")
    if worst is not None:
        _, j, k, value, tau = worst
        return (f"the target impedance itself asks joint {plant.joint_names[j]} for "
                f"{value:.3g} /s at t={times[k]:.4f} s, {worst[0]:.3g} times its velocity limit "
                f"{bounds.velocity[j]:.3g}: {_impedance_way(impedance, j, tau)}")
    return None


def _impedance_way(impedance: ImpedanceModel, j: int, tau: NDArray[np.float64]) -> str:
    """Why a target impedance asks too much of joint j, and the way out."""
    return (f"its reference answers the force with Md = {impedance.md[j]:.3g}, Kd = "
            f"{impedance.kd[j]:.3g} (a static deflection of {tau[j] / impedance.kd[j]:.3g} rad "
            f"under {tau[j]:.3g} N m); give that joint a heavier or stiffer target impedance, or "
            "apply a smaller force")


def _noise_torque(sim: Diagnosed, q0: NDArray[np.float64],
                  gain: NDArray[np.float64] | None) -> NDArray[np.float64] | None:
    """[N m] per joint: the torque the sensors' noise injects through the controller (1 sigma).

    tau_e = J^T f_m enters the torque one to one; a velocity error enters through the gain k,
    a position error through k k1 (e2 = de1 + k1 e1, k1 ~ 1 /s is neglected beside 1/dt).
    None without sensors.
    """
    s = sim.sensors
    if s is None:
        return None
    n = sim.plant.n
    torque = np.zeros(n)
    if sim.environment is not None and s.force_noise > 0:
        J = sim.plant.frame_jacobian(q0, sim.frame_id)[:3]
        torque += s.force_noise * np.linalg.norm(J, axis=0)
    if gain is not None:
        if s.velocity_cutoff is not None:  # differentiated encoders: sigma_q sqrt 2 / dt, filtered
            # the encoders' noise: sigma_q and the quantisation's uniform error res / sqrt 12
            sigma_q = np.sqrt(s.q_noise**2 + s.resolution(sim.revolute) ** 2 / 12.0)
            a = math.exp(-2 * math.pi * s.velocity_cutoff * sim.dt)
            sigma_v = sigma_q * math.sqrt(2.0) / sim.dt * math.sqrt((1 - a) / (1 + a))
        else:
            sigma_v = np.full(n, s.dq_noise)
        torque += np.asarray(gain, dtype=float) * sigma_v
    return torque
