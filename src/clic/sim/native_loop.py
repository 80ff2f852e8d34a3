"""The sampled-data loop of :meth:`clic.sim.simulator.Simulator.run`, compiled, for a :class:`NativeCLIC`.

The run goes in chunks of :data:`clic.sim.simulator.CHUNK_TICKS` ticks, cut where the plant changes (a
payload's attachment). For each chunk Python evaluates what the user supplies (the desired
motion at every tick, the environment's time part at every tick and RK4 stage time, the
sensors' noise, with the same expressions as the Python loop); the kernel then runs sensors,
controller, drives and RK4 plant with the environment's state-dependent part over the chunk in
one call and fills preallocated arrays, which go to the simulator's recorder (log decimation,
metrics) and divergence guard. Between chunks Python handles signals, so Ctrl-C stops a run
within one chunk's time.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..control.cartesian import TaskError, cartesian_constants
from ..control.impedance import ImpedanceModel
from ..control.native_clic import NativeCLIC
from ..control.trajectory import sample
from ..errors import ClicError, NativeUnavailableError, ShapeError, SimulationError
from ..model.native_robot import NativeRobot, kernel_model
from ..native import kernel
from ..native.layout import pack, pack_rows, split, width
from ..world.environments import Environment, Wall
from ..world.plant import Plant, PlantTruth
from ..world.sensors import NOISE, Noise, Sensors
from .guard import ran_away
from .recording import CHUNK_TICKS, NON_FINITE_DESIRED, Recorder

__all__ = ["LoopHost", "run_native"]


class LoopHost(Protocol):
    """What the compiled loop reads of the simulator that drives it (clic.sim.simulator.Simulator)."""

    controller: object
    impedance: ImpedanceModel | TaskError
    environment: Environment | None
    true_plant: Plant
    phase_dynamics: list[NativeRobot]
    truth: PlantTruth
    sensors: Sensors | None
    revolute: NDArray[np.bool_]
    frame_id: int
    dt: float
    substeps: int
    torque_limit: NDArray[np.float64] | None
    rate_limit: NDArray[np.float64] | None

    def switch_ticks(self) -> list[tuple[int, int]]:
        """[(first tick, phase index)] of the plant's phases."""

    def check_guard(self, k0: int, q: NDArray, dq: NDArray, u: NDArray) -> None:
        """Raise if a logged row is outside the divergence guard."""

    def failure(self, t: float, why: str, diverged: bool = False) -> SimulationError:
        """The error of a run that failed at time t (with the likely cause if it diverged)."""


def _forces(sim: LoopHost, K: object, t: NDArray, ticks: int
            ) -> tuple[NDArray | None, NDArray | None]:
    """The environment's time part c(t) at the ticks ``t`` and their RK4 stage times.

    The stage times are t + j h + {0, h/2, h} (the kernel's STAGE layout, one row per substep
    j). The run's last tick has no RK4 period: its stage rows stay zero (not evaluated).
    """
    env = sim.environment
    if env is None:
        return None, None
    dt, sub = sim.dt, sim.substeps
    h = dt / sub
    periods = t[t < (ticks - 1.5) * dt]  # every tick but the run's last
    tj = (periods[:, None] + np.arange(sub) * h).reshape(-1)  # (periods x substeps)
    times = {"start": tj, "middle": tj + 0.5 * h, "end": tj + h}
    stages = np.zeros((t.size * sub, width(K.STAGE, 0)))
    stages[:tj.size] = pack_rows(K.STAGE, {name: env.time_part(times[name]) for name in times},
                                 tj.size, 0, what="the force profile at the RK4 stages")
    return (np.ascontiguousarray(env.time_part(t), dtype=float),
            stages.reshape(t.size, sub, width(K.STAGE, 0)))


def _wall_row(K: object, wall: Wall) -> NDArray[np.float64]:
    """One wall as the kernel reads it (its WALL layout, its law by the kernel's WALL_LAWS)."""
    if wall.law not in K.WALL_LAWS:
        raise NativeUnavailableError(f"the kernel has no wall law {wall.law!r} (it has "
                                     f"{', '.join(K.WALL_LAWS)}): reinstall clic (pip install -e .)")
    return pack(K.WALL, {"point": wall.point, "normal": wall.normal, "k": wall.stiffness,
                         "d": wall.damping, "exponent": wall.exponent, "mu": wall.mu,
                         "v_slip": wall.v_slip, "law": K.WALL_LAWS.index(wall.law)}, 0,
                what="a wall")


def make_world(sim: LoopHost) -> object:
    """The kernel's World of ``sim``: environment, sensors, drives, Coulomb friction."""
    K = kernel()
    if tuple(map(tuple, K.NOISE)) != NOISE:  # the one layout Python declares too (sensors.NOISE)
        raise NativeUnavailableError(f"the kernel's noise row {K.NOISE} is not clic.world.sensors."
                                     f"NOISE {NOISE}: reinstall clic (pip install -e .)")
    env, sens, plant = sim.environment, sim.sensors, sim.true_plant
    empty = np.zeros(0)
    walls = env.walls if env is not None else ()
    s = sens or Sensors()
    settings = K.WorldSettings(
        K=np.asarray(env.spring_K if env is not None else np.zeros((3, 3)), dtype=float),
        D=np.asarray(env.spring_D if env is not None else np.zeros((3, 3)), dtype=float),
        walls=np.array([_wall_row(K, w) for w in walls]).reshape(len(walls), width(K.WALL, 0)),
        sensors=sens is not None, res=s.resolution(sim.revolute), q_sigma=s.q_noise,
        dq_sigma=s.dq_noise, f_sigma=s.force_noise, diff_velocity=s.velocity_cutoff is not None,
        a_v=Sensors.weight(s.velocity_cutoff, sim.dt), a_f=Sensors.weight(s.force_cutoff, sim.dt),
        bias=np.asarray(s.force_bias, dtype=float), delay_m=s.delay, delay_u=sim.actuators.delay,
        limit=empty if sim.torque_limit is None else sim.torque_limit,
        rate=empty if sim.rate_limit is None else sim.rate_limit,
        coulomb=empty if plant.coulomb is None else plant.coulomb, v_c=plant.coulomb_velocity)
    return K.World(kernel_model(plant.first.description), settings)


def _chunks(ticks: int, switches: list[tuple[int, int]]) -> Iterator[tuple[int, int, int]]:
    """(k0, count, phase) of the chunks: CHUNK_TICKS long, cut at the plant's changes (lazily)."""
    cuts = sorted(k for k, _ in switches if 0 < k < ticks)
    phase_at = dict(switches)
    a, phase = 0, 0
    while a < ticks:
        b = min((a // CHUNK_TICKS + 1) * CHUNK_TICKS, ticks)
        b = min([b, *(c for c in cuts if a < c < b)])
        phase = phase_at.get(a, phase)
        yield a, b - a, phase
        a = b


ErrorRows = Callable[..., NDArray[np.float64]]


def error_rows(target: ImpedanceModel | TaskError, dt: float) -> ErrorRows:
    """``target.error`` on a chunk's rows; a Cartesian target's compiled (the kernel's TaskError).

    A joint target's error is a few numpy operations on the rows; a Cartesian one queries the
    frame's kinematics twice per tick, which in Python costs ten times the compiled tick.
    """
    if not isinstance(target, TaskError) or type(target).error is not TaskError.error:
        return target.error  # a subclass with an error of its own keeps it
    K, robot = kernel(), target.kin.robot
    compiled = K.TaskError(robot=NativeRobot(robot).state,  # a state of its own
                           cartesian=cartesian_constants(K, robot, target.target, dt), md=target.md)

    def rows(q: NDArray, dq: NDArray, ddq: NDArray, qd: NDArray, dqd: NDArray, ddqd: NDArray,
             tau_e: NDArray) -> NDArray[np.float64]:
        return compiled.rows(q=q, dq=dq, ddq=ddq, q_d=qd, dq_d=dqd, ddq_d=ddqd, tau_e=tau_e)

    return rows


def run_native(sim: LoopHost, q0: NDArray, dq0: NDArray, ticks: int,
               recorder: Recorder, progress: Callable[[float], None] | None) -> None:
    """Run ``ticks`` control periods in the kernel, chunk by chunk, into ``recorder``.

    Raises:
        SimulationError: the divergence guard, a non-finite torque or state, or a plant or
            model outside its workspace (the message names the time, like the Python loop's).

    """
    ctrl = sim.controller
    assert isinstance(ctrl, NativeCLIC)
    n, p, dt = ctrl.robot.n, ctrl.p, sim.dt
    K = kernel()
    world = make_world(sim)
    noise = Noise(sim.sensors.seed, n) if sim.sensors is not None else None
    ww = width(K.WORLD_OUT, n)
    q = np.array(q0, dtype=float)
    dq = np.array(dq0, dtype=float)
    u_prev = np.zeros(n)
    done = np.zeros(2, dtype=np.int32)
    error = error_rows(sim.impedance, dt)
    tel = np.zeros(0)
    for k0, count, phase in _chunks(ticks, sim.switch_ticks()):
        plant = sim.phase_dynamics[phase]
        t = (k0 + np.arange(count)) * dt
        # what the user supplies is checked before it crosses into the kernel: the chunk stops
        # before the first tick with a non-finite input, which then fails as in the Python loop
        try:
            d = sample(ctrl.trajectory, t)
            desired = pack_rows(K.DESIRED, {"q_d": d.q, "dq_d": d.dq, "ddq_d": d.ddq}, count, n,
                                what="the desired trajectory")
            f_tick, f_stage = _forces(sim, K, t, ticks)
            if f_tick is not None and f_tick.shape != (count, 3):
                raise ShapeError(f"the force profile returned shape {f_tick.shape[1:]} per "
                                 "instant, expected (3,) [N]")
        except ClicError as exc:
            raise sim.failure(k0 * dt, str(exc)) from exc
        desired_ok = np.isfinite(desired).all(axis=1)
        force_ok = (np.ones(count, dtype=bool) if f_tick is None or f_stage is None else
                    np.isfinite(f_tick).all(axis=1) & np.isfinite(f_stage.reshape(count, -1)).all(axis=1))
        good = desired_ok & force_ok
        bad = None if good.all() else int(np.argmin(good))
        # the Python loop's words: clic.sim.recording.check_force for the force
        why = (None if bad is None else NON_FINITE_DESIRED if not desired_ok[bad] else
               "the force profile returned non-finite values at this tick or its RK4 stages")
        if bad == 0:
            raise sim.failure(k0 * dt, why)
        count = count if bad is None else bad
        t, desired = t[:count], desired[:count]
        if f_tick is not None and f_stage is not None:
            f_tick, f_stage = np.ascontiguousarray(f_tick[:count]), np.ascontiguousarray(f_stage[:count])
        out = np.zeros((count, width(K.OUT, n)))
        u, tau_e = np.zeros((count, n)), np.zeros((count, n))
        tel = np.zeros((count, width(K.TELEMETRY, n, p)))
        wout = np.zeros((count, ww))
        draws = None if noise is None else noise.rows(k0, count)
        try:
            K.simulate(plant=plant.state, controller=ctrl.kernel, world=world, k0=k0,
                       count=count, ticks=ticks, dt=dt, substeps=sim.substeps,
                       frame=sim.frame_id, q=q, dq=dq, u_prev=u_prev, desired=desired,
                       f_tick=f_tick, f_stage=f_stage, noise=draws, out=out, u_out=u,
                       tau_out=tau_e, telem=tel, world_out=wout, done=done)
            failed = None
        except ClicError as exc:
            failed = exc
        rows = int(done[0])
        state = split(K.OUT, out, n)
        sim.check_guard(k0, state["q"][:rows], state["dq"][:rows], u[:rows])  # the first violation wins
        if failed is not None:
            raise sim.failure(int(done[1]) * dt, str(failed), diverged=ran_away(failed)) from failed
        series = {"t": t, **state, "u": u, "tau_e": tau_e, **split(K.DESIRED, desired, n),
                  **split(K.WORLD_OUT, wout, n),
                  "theta_plant": np.broadcast_to(sim.truth.theta[phase], (count, p))}
        series["e"] = error(series["q"], series["dq"], series["ddq"], series["q_d"],
                            series["dq_d"], series["ddq_d"], tau_e)
        telemetry = split(K.TELEMETRY, tel, n, p)
        telemetry.pop("T_e")
        series.update(telemetry)
        recorder.add(k0, series)
        if bad is not None:
            raise sim.failure((k0 + bad) * dt, why)
        if progress is not None:
            progress((k0 + count) / ticks)
    ctrl.finish_run(float((ticks - 1) * dt), tel[-1])
