"""Check a robot's dynamics and regressors against independent references, as a table.

Examples:
    clic-validate                      # the paper's five-bar (or python scripts/validate_model.py)
    clic-validate --robot panda
    clic-validate --robot my_robot.urdf --lock gripper_joint

For the five-bar the references include the paper's closed form (Eqs. 32-36); for every robot
Pinocchio's RNEA/CRBA, and for closed chains Pinocchio's constraint dynamics of the full tree.
--mujoco adds MuJoCo (the mujoco extra): M, g and C dq of the same URDF, computed torque run in
both closed loops, and on a closed chain whether MuJoCo keeps clic's assembly branch.
Exits with status 1 if a check fails.

"""

from __future__ import annotations

import argparse

from ..model.description import load_robot
from ..model.state import Robot
from ..model.urdf import known_robots
from ..model.validation import Check, random_states, run_checks
from . import run_main

#: random states of the MuJoCo rows (each builds MuJoCo's data once; 50 is plenty)
MUJOCO_STATES = 50
#: [s] the closed loops compared, and [rad] the largest gap of q they may have: a tree's loops
#: differ by rounding; a closed chain's by MuJoCo's soft equalities (measured 3.9e-9 on the
#: five-bar, 1.4e-8 on the non-parallel one over 2 s)
LOOP_SECONDS, LOOP_TOL, CLOSED_LOOP_TOL = 2.0, 1e-8, 1e-7


def mujoco_loop_checks(name: str, robot: Robot, locked: list[str]) -> tuple[list[Check], list[str]]:
    """Computed torque on the robot's generic task in clic's loop and MuJoCo's, and notes.

    A closed chain starts from the best-conditioned of 20 random postures (away from its folds,
    where MuJoCo's equalities are singular); a second run from the robot's reference posture
    says whether MuJoCo kept clic's assembly branch there.
    """
    import numpy as np

    from ..scenarios.generic import generic_scenario
    from ..sim.run import run
    from ..sim.scenario import with_engine

    kwargs = {"locked_joints": locked} if locked else {}
    closed = robot.closures is not None
    home = (min((s[0] for s in random_states(robot, 20, 1)), key=robot.closure_condition)
            if closed else None)
    sc = generic_scenario(name, duration=LOOP_SECONDS, home=home,
                          excitation="none" if closed else "designed")
    if kwargs:
        import dataclasses

        sc = dataclasses.replace(sc, robot_kwargs={**sc.robot_kwargs, **kwargs})
    ours, theirs = run(sc, "ct"), run(with_engine(sc, "mujoco"), "ct")
    gap = float(np.max(np.abs(ours.series["q"] - theirs.series["q"])))
    where = f" (condition {robot.closure_condition(home):.3g})" if closed else ""
    rows = [Check(f"q, computed torque, {LOOP_SECONDS:g} s{where}",
                  "MuJoCo's loop (RK4)", gap, CLOSED_LOOP_TOL if closed else LOOP_TOL)]
    notes = []
    if closed:
        ref = _reference_task(name, robot)
        branch = run(with_engine(ref, "mujoco"), "ct").params["plant"]["branch"]
        left = branch["left_at"]
        notes.append(
            f"\nMuJoCo from the reference posture q = {np.round(robot.q_ref, 3)} (condition "
            f"{robot.closure_condition(robot.q_ref):.3g}): "
            + (f"left clic's assembly branch at t = {left:g} s (passive joints up to "
               f"{branch['max_gap']:.3g} rad away): a constraint-based engine at a singular "
               "posture (docs/mujoco.md)" if left is not None else
               f"kept clic's assembly branch (passive joints within {branch['max_gap']:.2g} rad)"))
    return rows, notes


def _reference_task(name: str, robot: Robot):  # type: ignore[no-untyped-def]
    """The generic task from the robot's reference posture (its URDF's assembly)."""
    from ..scenarios.generic import generic_scenario

    return generic_scenario(name, duration=LOOP_SECONDS, home=robot.q_ref, excitation="none")


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    parser = argparse.ArgumentParser(prog="clic-validate", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog=__doc__.split("\n\n", 1)[1])
    parser.add_argument("--robot", default="five_bar",
                        help=f"robot name ({', '.join(known_robots())}) or URDF path "
                             "(default: five_bar)")
    parser.add_argument("--lock", action="append", default=[], metavar="JOINT",
                        help="lock a joint at zero (repeatable), e.g. a gripper's fingers")
    parser.add_argument("--states", type=int, default=100,
                        help="number of random states compared (default: 100)")
    parser.add_argument("--params", action="store_true", help="also list the base parameters")
    parser.add_argument("--mujoco", action="store_true",
                        help="also compare with MuJoCo (pip install -e \".[mujoco]\")")
    parser.add_argument("--no-inertia-check", action="store_true",
                        help="load a robot whose inertias are physically impossible anyway "
                             "(see clic.model.consistency)")
    args = parser.parse_args(argv)
    if args.states < 1:
        parser.error("--states must be >= 1")
    return run_main(lambda: _validate(args))


def _validate(args: argparse.Namespace) -> int:
    """Load the robot, print the comparison table; 1 if a check failed."""
    robot = load_robot(args.robot, locked_joints=args.lock, check_inertia=not args.no_inertia_check)
    n_fric = sum(1 for s in robot.base.names if s.startswith("kv_"))
    print(robot)
    print(f"independent joints: {robot.joint_names}   passive: {robot.passive_names or '-'}")
    print(f"base parameters: {robot.base.rank} ({robot.base.rank - n_fric} inertial + "
          f"{n_fric} friction) of {robot.pi.size} full")
    rows = run_checks(robot, count=args.states)
    notes: list[str] = []
    if args.mujoco:
        from ..mujoco.validation import dynamics_checks

        rows += dynamics_checks(robot, count=min(args.states, MUJOCO_STATES))
        loop_rows, notes = mujoco_loop_checks(args.robot, robot, args.lock)
        rows += loop_rows
    w1 = max(len(r.quantity) for r in rows)
    w2 = max(len(r.reference) for r in rows)
    print(f"\n{'quantity':<{w1}}  {'reference':<{w2}}  {'max error':>10}  {'tol':>7}  ok")
    print("-" * (w1 + w2 + 28))
    for r in rows:
        print(f"{r.quantity:<{w1}}  {r.reference:<{w2}}  {r.max_error:10.2e}  {r.tolerance:7.0e}  "
              f"{'yes' if r.passed else 'NO'}")
    if args.params:
        print("\nbase parameters (true values):")
        for name, value in zip(robot.base.names, robot.theta, strict=True):
            print(f"  {value:+.6g}  {name}")
    for note in notes:
        print(note)
    failed = [r for r in rows if not r.passed]
    print(f"\n{len(rows) - len(failed)}/{len(rows)} checks passed on {args.states} random states")
    return 1 if failed else 0
