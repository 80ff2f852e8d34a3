"""Identify a robot's base parameters, friction and armature from a log of t, q, dq and tau.

The log is a CSV file (t, q.<joint>, dq.<joint>, tau.<joint>), an NPZ file (t, q, dq, tau,
joint_names), a ROS 1 or ROS 2 bag (a sensor_msgs/JointState topic, --topic; the identify
extra) or a folder of four text files with one number per line (time, positions,
velocities, torques; the Franka log of Gaz et al., RA-L 2019, is one: see
docs/identification.md for where to get it). Repeated samples are dropped and the rest is
resampled uniformly (the report says what was done). Both forms are fitted: CLIC's filtered
form and the classic one with a zero-phase filter (clic.identify.fit). The end of the log
(--holdout) or another log (--validate) measures them. Writes into --out: identification.json
(the parameters by name with their standard errors, per form), identification.md (the report)
and identification.png (measured against predicted torque on the held-out data).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidArgumentError
from ..identify.fit import (
    ALPHA,
    CUTOFF,
    FORMS,
    HOLDOUT,
    Identification,
    evaluate,
    fit,
    relative_rms,
    rows,
)
from ..identify.logs import (
    VELOCITIES,
    VELOCITY_CUTOFF,
    JointLog,
    Preparation,
    prepare,
    read_log,
    velocity_from_positions,
)
from ..identify.published import MODELS, load_published
from ..model.description import load_robot
from ..model.joint_terms import PREFIX
from ..model.urdf_export import write_urdf
from ..sim.backend import resolve
from ..util.files import check_output_dir, write_text
from . import add_backend, positive, progress_bar, run_main


def _fraction(text: str) -> float:
    value = positive(float, "--holdout")(text)
    if not value < 1.0:  # type: ignore[operator]
        raise argparse.ArgumentTypeError(f"--holdout must be below 1, got {text!r}")
    return float(value)  # type: ignore[arg-type]


def parser() -> argparse.ArgumentParser:
    """The program's arguments."""
    p = argparse.ArgumentParser(prog="clic-identify", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("log", help="the log: a .csv, a .npz, a ROS bag or a folder of text files")
    p.add_argument("--topic", default=None,
                   help="a ROS bag's sensor_msgs/JointState topic (default: its only one)")
    p.add_argument("--robot", default="panda", help="robot name or URDF path (default panda)")
    p.add_argument("--without", nargs="+", default=[], metavar="LINK",
                   help="links removed with everything they carry (a tool or hand that was not "
                        "mounted while logging, e.g. panda_hand)")
    p.add_argument("--friction", default="viscous+coulomb+offset",
                   help="the friction terms identified: 'none' or terms of viscous, coulomb, "
                        "offset joined by '+' (default viscous+coulomb+offset)")
    p.add_argument("--armature", action="store_true", help="identify armature too")
    p.add_argument("--form", default="both", choices=[*FORMS, "both"],
                   help="the regressor rows' form (default both)")
    p.add_argument("--alpha", type=positive(float, "--alpha"), default=ALPHA,
                   help=f"[1/s] the filtered form's bandwidth (default {ALPHA:g})")
    p.add_argument("--cutoff", type=positive(float, "--cutoff"), default=CUTOFF,
                   help=f"[Hz] the classic form's zero-phase cut-off (default {CUTOFF:g})")
    check = p.add_mutually_exclusive_group()
    check.add_argument("--holdout", type=_fraction, default=HOLDOUT, metavar="FRACTION",
                       help=f"the end of the log held out (default {HOLDOUT:g})")
    check.add_argument("--validate", metavar="LOG", help="measure on this log instead")
    p.add_argument("--velocity", choices=VELOCITIES, default="log",
                   help="the velocity: the log's (default) or q differentiated through a "
                        f"zero-phase {VELOCITY_CUTOFF:g} Hz filter (position): no lag")
    p.add_argument("--consistent", action="store_true",
                   help="also the physically consistent fit: every link's pseudo-inertia "
                        "positive semidefinite, pulled toward the URDF (needs the identify "
                        "extra: cvxpy, clarabel)")
    p.add_argument("--compare", action="append", default=[], metavar="MODEL",
                   help="also measure a published model: a name ("
                        f"{', '.join(MODELS)}: Gaz et al., RA-L 2019, the Panda without its hand, "
                        "with its sigmoid friction) or a JSON file of per-link mass, centre of "
                        "mass and inertia with a friction law (clic.identify.published); "
                        "repeatable")
    p.add_argument("--urdf", action="store_true",
                   help="with --consistent: also write each form's consistent fit as a URDF "
                        "(identified_<form>.urdf: each body's inertia on its joint's child "
                        "link, damping and Coulomb friction in <dynamics>; a URDF has no offset "
                        "or armature, which are dropped and named)")
    p.add_argument("--held-torque", action="store_true",
                   help="the logged torque is a command held between samples (a simulator's or "
                        "a drive's), not a sampled measurement")
    p.add_argument("--rate", type=positive(float, "--rate"), default=None, metavar="HZ",
                   help="resampling rate (default: the log's median step)")
    p.add_argument("--out", default="identification", help="output folder")
    p.add_argument("--no-figure", action="store_true", help="no figure (no matplotlib needed)")
    add_backend(p)
    return p


def _load(path: str, robot: Any, rate: float | None, topic: str | None = None
          ) -> tuple[JointLog, Preparation]:
    log = read_log(path, robot.joint_names, topic).ordered(robot.joint_names)
    return prepare(log, rate, robot.lower, robot.upper)


def _table(rows_: list[tuple[str, float | None, float | None]]) -> list[str]:
    out = ["| model | training | held out |", "|---|---|---|"]
    for name, train, hold in rows_:
        cell = (lambda v: "-" if v is None else f"{v:.4f}")  # noqa: E731
        out.append(f"| {name} | {cell(train)} | {cell(hold)} |")
    return out


def report(results: list[Identification], baselines: list[tuple[str, Any, Any]],
           prep: Preparation, source: str) -> str:
    """The Markdown report."""
    lines = [f"# Identification of {results[0].robot} from {source}", "",
             f"The log: {prep.describe()}.", "",
             "Relative RMS of each joint's torque, ||tau - Y theta|| / ||tau||, averaged over "
             "the joints (classic form: zero-phase filtered torque):", ""]
    table = [(name, float(np.mean(tr)), None if ho is None else float(np.mean(ho)))
             for name, tr, ho in baselines]
    for r in results:
        table.append((f"least squares, {r.form} form", float(r.rms_train.mean()),
                      None if r.rms_holdout is None else float(r.rms_holdout.mean())))
        if r.consistent is not None:
            c = r.consistent
            table.append((f"physically consistent, {r.form} form", float(np.mean(c["rms_train"])),
                          None if c["rms_holdout"] is None else float(np.mean(c["rms_holdout"]))))
    lines += _table(table) + [""]
    for r in results:
        lines += [f"## {r.form} form", "",
                  f"Rank {r.rank} of {len(r.names)} base parameters; condition number of the "
                  f"column-scaled regressor {r.cond:.1f}; fitted in {r.seconds:.1f} s.", "",
                  "| joint | sigma [N m] | training | held out |", "|---|---|---|---|"]
        for j, name in enumerate(r.joint_names):
            hold = "-" if r.rms_holdout is None else f"{r.rms_holdout[j]:.4f}"
            lines.append(f"| {name} | {r.joint_sigma[j]:.4f} | {r.rms_train[j]:.4f} | {hold} |")
        if r.inconsistent:
            lines += ["", "Physically inconsistent (a pseudo-inertia not positive semidefinite in "
                      "the full parameters that give this estimate, nearest the "
                      + ("consistent fit's" if r.consistent is not None else "URDF's") + "): "
                      + ", ".join(f"the body of {r.bodies[i]}" for i in r.inconsistent) + "."]
        if r.consistent is not None:
            pi = r.consistent["pi"]
            lines += ["", "The consistent fit's masses [kg] (URDF's in brackets): "
                      + ", ".join(f"{b} {pi[10 * i]:.3f} ({r.urdf_pi[10 * i]:.3f})"
                                  for i, b in enumerate(r.bodies)) + "."]
        lines += ["", "| parameter | value | sigma | URDF |", "|---|---|---|---|"]
        lines += [f"| {nm} | {v:.6g} | {s:.3g} | {u:.6g} |"
                  for nm, v, s, u in zip(r.names, r.theta, r.sigma, r.theta_prior, strict=True)]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    args = parser().parse_args(argv)

    def body() -> int:
        if args.urdf and not args.consistent:
            raise InvalidArgumentError("--urdf writes the consistent fit's links: add "
                                       "--consistent (a least-squares fit gives base parameters "
                                       "only, which no set of links need give)")
        out = check_output_dir(args.out)
        robot = load_robot(args.robot, friction=args.friction, armature=args.armature,
                           without=args.without)
        published = [load_published(m) for m in args.compare]
        for model in published:  # refused before the log is read
            model.check(robot)
        dyn = resolve(args.backend).dynamics(robot)
        log, prep = _load(args.log, robot, args.rate, args.topic)
        if args.validate:
            train, (check, _) = log, _load(args.validate, robot, args.rate, args.topic)
        else:
            cut = int(round(log.t.size * (1.0 - args.holdout)))
            train, check = log.part(0, cut), log.part(cut, log.t.size)
        forms = FORMS if args.form == "both" else (args.form,)
        # every model is measured on the same classic-form rows: built once
        seen = ((velocity_from_positions(train), velocity_from_positions(check))
                if args.velocity == "position" else (train, check))
        train_rows, check_rows = (rows(dyn, log_, "classic", args.alpha, args.cutoff,
                                       args.held_torque) for log_ in seen)
        measured = (train_rows, check_rows)
        results = []
        with progress_bar("identify") as bar:
            for i, form in enumerate(forms):
                results.append(fit(robot, dyn, train, check, form, args.alpha, args.cutoff, prep,
                                   velocity=args.velocity, held=args.held_torque,
                                   physical=args.consistent, evaluation=measured,
                                   progress=lambda f, i=i: bar((i + f) / (len(forms) + 1))))
            # the URDF's own model, as loaded and with its friction fitted
            urdf = robot.parametrisation().theta_true
            joint_terms = tuple(f"{prefix}_" for prefix in PREFIX.values())
            inertial = np.array([not name.startswith(joint_terms)
                                 for name in robot.parametrisation().names])
            friction_fit = fit(robot, dyn, *seen, "classic", args.alpha, args.cutoff, prep,
                               fixed=inertial, held=args.held_torque, evaluation=measured,
                               progress=lambda f: bar((len(forms) + f) / (len(forms) + 1)))
        what = f"the URDF ({robot.name}" + (f" without {', '.join(args.without)}"
                                           if args.without else "") + ")"
        baselines = [(f"{what} as loaded", evaluate(train_rows, urdf), evaluate(check_rows, urdf)),
                     (f"{what}, friction fitted", friction_fit.rms_train, friction_fit.rms_holdout)]
        for model in published:
            baselines.append((f"{model.name}" + (f" with its {model.law} friction" if model.law
                                                 else ""),
                              *(relative_rms(r.y, model.predict(robot, r))
                                for r in (train_rows, check_rows))))
        if args.without:  # the robot as it loads by default, with what was not mounted
            whole = load_robot(args.robot)
            whole_dyn = resolve(args.backend).dynamics(whole)
            theta = whole.parametrisation().theta_true
            baselines.insert(0, (f"the URDF ({whole.name}) as loaded",
                                 *(evaluate(rows(whole_dyn, log_, "classic", args.alpha,
                                                 args.cutoff, args.held_torque), theta)
                                   for log_ in seen)))
        text = report(results, baselines, prep, str(args.log))
        doc = {"log": str(args.log), "preparation": prep.describe(),
               "robot": {"name": robot.name, "without": args.without, "friction": args.friction,
                         "armature": args.armature},
               "baselines": [{"model": name, "rms_train": np.asarray(tr).tolist(),
                              "rms_holdout": np.asarray(ho).tolist()}
                             for name, tr, ho in baselines],
               "forms": {r.form: r.to_json() for r in results}}
        for r in results if args.urdf else []:
            identified = load_robot(args.robot, friction=args.friction, armature=args.armature,
                                    without=args.without, parameters=r.consistent["pi"])
            path = write_urdf(identified.description, Path(out) / f"identified_{r.form}.urdf",
                              drop=True)
            lost = [name for name, v in (("offsets", identified.description.offset),
                                         ("armature", identified.description.armature))
                    if np.any(np.asarray(v) != 0)]
            print(f"wrote {path}" + (f" (without the {' and '.join(lost)}, which a URDF cannot "
                                     "hold: load_robot(..., parameters=identification.json) "
                                     "keeps them)" if lost else ""))
        write_text(Path(out) / "identification.json", json.dumps(doc, indent=1) + "\n")
        write_text(Path(out) / "identification.md", text + "\n")
        print(text.split("\n## ")[0])
        if not args.no_figure:
            from clic_viz.figures import identification_figure

            preds = {f"{r.form} form": check_rows.Y @ r.theta for r in results}
            preds[f"{what} as loaded"] = check_rows.Y @ urdf
            for model in published:
                preds[model.name] = model.predict(robot, check_rows)
            path = identification_figure(check_rows.t, check_rows.y, preds, robot.joint_names,
                                         Path(out) / "identification.png")
            print(f"wrote {path}")
        print(f"wrote {Path(out) / 'identification.json'} and {Path(out) / 'identification.md'}")
        return 0

    return run_main(body)
