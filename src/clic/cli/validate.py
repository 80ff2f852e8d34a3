"""Check a robot's dynamics and regressors against independent references, as a table.

Examples:
    clic-validate                      # the paper's five-bar (or python scripts/validate_model.py)
    clic-validate --robot panda
    clic-validate --robot my_robot.urdf --lock gripper_joint

For the five-bar the references include the paper's closed form (Eqs. 32-36); for every robot
Pinocchio's RNEA/CRBA, and for closed chains Pinocchio's constraint dynamics of the full tree.
Exits with status 1 if a check fails.

"""

from __future__ import annotations

import argparse

from ..model.description import load_robot
from ..model.urdf import known_robots
from ..model.validation import run_checks
from . import run_main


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
    failed = [r for r in rows if not r.passed]
    print(f"\n{len(rows) - len(failed)}/{len(rows)} checks passed on {args.states} random states")
    return 1 if failed else 0
