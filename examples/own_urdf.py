"""Your own robot: load a URDF, validate its model, run CLIC on the generic task.

    python examples/own_urdf.py [NAME_OR_URDF]

Any example-robot-data name (panda, ur5, ...) or a path to a URDF file works; closed chains are
declared with clic's <constraint> element (docs/robots.md). The validation compares the
model with independent references (RNEA, CRBA, constraint dynamics, the momentum identity)
at random states, as ``clic-validate --robot NAME`` does.
"""

import sys

import clic
from clic.model.validation import run_checks

name = sys.argv[1] if len(sys.argv) > 1 else "double_pendulum"
robot = clic.load_robot(name)
print(f"{robot.name}: {robot.n} joints, {robot.base.rank} base parameters")
checks = run_checks(robot, count=20)
for check in checks:
    print(f"  {'ok ' if check.passed else 'BAD'} {check.quantity} against {check.reference}: "
          f"{check.max_error:.1e} (tolerance {check.tolerance:.0e})")
if not all(check.passed for check in checks):
    sys.exit(f"{robot.name}: the model failed validation")

task = clic.generic_scenario(name)  # an exciting task, gains by rules from the robot's own model
result = clic.run(task, "clic")  # the task's 5 s at 1 kHz
m = result.metrics()
print(f"CLIC: T_e {result.T_e} s, max |e| over the last 2 s {m['e_max_last2s']:.3g} N m, "
      f"parameter error {m['theta_rel_error']:.2%}, peak torque {m['u_peak']:.1f} N m")
