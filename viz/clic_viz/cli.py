"""Simulate a closed-loop run and animate it in Meshcat (the main job).

With no arguments: the paper's Case 1 with CLIC at 1 kHz on the five-bar, 18 s. With --robot
(an example-robot-data name or a URDF path) the generic scenario of that robot is run instead
(clic.scenarios.generic_scenario: sums of sines around a home posture, the force shape (38)
at the tool frame, Case 1's impedance per unit inertia), 5 s by default. The page shows
every link (URDF geometry and colours; passive links and the closure joint move), the
interaction force as an arrow at P (2 cm per N by default; green while beta encourages the
motion, red while it suppresses it), translucent ghosts of the reference q_r (cyan) and the
desired q_d (grey), and the path of P (orange). Use Meshcat's Animations panel to play, pause
and scrub. The Meshcat server listens on 127.0.0.1 only and is shut down on exit (Ctrl-C).

With --scenario NAME (clic.scenarios.SCENARIOS: the paper's cases, the five-bar at a
wall, the Panda on a table, the Panda taking a payload, and the Panda simulated by MuJoCo)
that scenario is run instead of the
--case / --robot one, for its own duration by default; its walls are drawn as translucent grey
boards, and the force arrow then ends at the force frame (the wall pushes on it). The realism
flags (--noise, --delay, --command-delay, --torque-limit, --rate-limit, --sensor-seed, --coulomb)
override the scenario's settings (clic.with_realism); when the force sensor's
reading differs from the true force, it is drawn as a thinner blue arrow beside the true one.
--engine mujoco has MuJoCo simulate the plant of any of them (docs/mujoco.md).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from dataclasses import fields
from pathlib import Path

from clic.cli import add_backend, positive, progress_bar, run_main
from clic.scenarios.generic import generic_scenario
from clic.scenarios.paper import paper_case
from clic.sim.controllers import CONTROLLERS
from clic.sim.run import run
from clic.sim.scenario import ENGINES, with_engine, with_realism
from clic.util.files import check_output_file, write_text
from clic.world.realism import REALISM, Realism


def _scenario_names() -> list[str]:
    from clic.scenarios import SCENARIOS

    return list(SCENARIOS)


def _torque_limit(text: str) -> object:
    """--torque-limit: ``urdf``, ``none`` or a positive number [N m]."""
    if text in ("urdf", "none"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--torque-limit must be urdf, none or a number [N m], got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"--torque-limit must be a finite number > 0, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, run, and return the exit status."""
    p = argparse.ArgumentParser(prog="clic-animate", description=__doc__.split("\n\n")[0],
                                epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", default="five_bar",
                   help="five_bar (the paper's cases), an example-robot-data name (panda, ur5, "
                        "double_pendulum, z1, ...) or a URDF path (default five_bar)")
    p.add_argument("--frame", default=None,
                   help="frame where the force acts, for --robot other than five_bar "
                        "(default: the tool frame)")
    p.add_argument("--ignore-effort", action="store_true",
                   help="with --robot: run although the URDF's effort limits are below the "
                        "gravity torque (placeholders); the divergence guard then does not bound "
                        "the torque")
    p.add_argument("--case", type=int, choices=(1, 2), default=1,
                   help="the paper's impedance profile: 1 (Kd = 21 I) or 2 (Kd = 30 I); default 1")
    p.add_argument("--controller", choices=list(CONTROLLERS), default="clic", metavar="NAME",
                   help="controller (default clic): "
                        + "; ".join(f"{k}: {v.description}" for k, v in CONTROLLERS.items()))
    p.add_argument("--rate", type=positive(float, "--rate"), default=1000.0, metavar="HZ",
                   help="control rate [Hz] (default 1000)")
    p.add_argument("--duration", type=positive(float, "--duration"), default=None, metavar="S",
                   help="simulated time [s] (default: the paper's 18 s, 5 s for other robots)")
    p.add_argument("--speed", type=positive(float, "--speed"), default=1.0, metavar="X",
                   help="playback speed, 1 = real time (default 1)")
    p.add_argument("--force-scale", type=positive(float, "--force-scale"), default=0.02,
                   metavar="M_PER_N", help="arrow length per newton [m/N] (default 0.02)")
    p.add_argument("--fps", type=positive(float, "--fps"), default=30.0,
                   help="animation frames per second (default 30)")
    p.add_argument("--save", metavar="PATH.html", type=Path,
                   help="also write a self-contained static HTML page of the animation")
    p.add_argument("--plot", metavar="PATH.png", type=Path,
                   help="also write the paper-style figure of the same run")
    p.add_argument("--no-wait", action="store_true",
                   help="build the scene, write --save/--plot and exit instead of serving until "
                        "Ctrl-C (the page is then only in the --save file)")
    p.add_argument("--log-every", type=positive(int, "--log-every"), default=1, metavar="K",
                   help="keep every K-th tick of the run (default 1); the animation shows --fps "
                        "frames per second anyway, the metrics use every tick")
    p.add_argument("--scenario", choices=_scenario_names(), default=None, metavar="NAME",
                   help="a named scenario instead of --case / --robot: "
                        + ", ".join(_scenario_names()) + " (its own duration by default)")
    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="what simulates the plant: clic (its own RK4 of its model) or mujoco "
                        "(MuJoCo, the mujoco extra: pip install -e \".[mujoco]\"); default: the "
                        "scenario's")
    real = p.add_argument_group("realism (override the scenario's; default: keep them)")
    for f in fields(Realism):  # one option per realism setting (clic.world.realism)
        flag, kind = "--" + f.name.replace("_", "-"), f.metadata["kind"]
        parse = (_torque_limit if kind == "limit" else
                 positive(int if kind.startswith("int") else float, flag,
                          allow_zero=kind.endswith(">=0")))
        real.add_argument(flag, type=parse, metavar=f.metadata["metavar"], help=f.metadata["help"])
    add_backend(p)
    args = p.parse_args(argv)
    for opt, suffix in (("save", ".html"), ("plot", ".png")):
        path = getattr(args, opt)
        if path is not None and path.suffix.lower() != suffix:
            p.error(f"--{opt} must end in {suffix}, got {str(path)!r}")
    return run_main(lambda: _run(args))


def _scenario(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    """The scenario the arguments select, with the realism flags applied."""
    if args.scenario is not None:
        from clic.scenarios import get

        scenario = get(args.scenario)
    elif args.robot == "five_bar":
        scenario = paper_case(args.case)
    else:
        scenario = generic_scenario(args.robot, frame=args.frame, rate_hz=args.rate,
                                    effort_limits="ignore" if args.ignore_effort else "urdf")
    overrides = {name: getattr(args, name) for name in REALISM if getattr(args, name) is not None}
    if overrides:
        scenario = with_realism(scenario, **overrides)
    if args.engine is not None:
        scenario = with_engine(scenario, args.engine)
    return scenario


def _run(args: argparse.Namespace) -> int:
    """Check, simulate (Ctrl-C: status 130), then show until Ctrl-C (status 0)."""
    from .animation import animate, check_frames
    from .scene import check_meshes
    from .server import meshcat_server

    # everything that can be refused is checked before the simulation runs
    for path, what in ((args.save, "--save"), (args.plot, "--plot")):
        if path is not None:
            check_output_file(path, what)
    scenario = _scenario(args)
    robot = scenario.load_robot()
    check_meshes(robot)
    duration = args.duration or scenario.duration
    check_frames(duration, args.fps, args.speed)
    engine = " (the plant simulated by MuJoCo)" if scenario.engine == "mujoco" else ""
    print(f"{scenario.name}: {CONTROLLERS[args.controller].description} at {args.rate:g} Hz, "
          f"{duration:g} s on {scenario.robot}{engine}, force at {scenario.frame}")
    with progress_bar("simulating") as bar:
        result = run(scenario, args.controller, args.rate, duration=duration, progress=bar,
                     log_every=args.log_every, backend=args.backend)
    m = result.metrics()
    window = "over the last 2 s" if result.t[-1] > 2.0 else f"over the whole {result.t[-1]:g} s run"
    err = m["theta_rel_error"]
    print(f"max |e| {window} {m['e_max_last2s']:.4f} N m, T_e = {m['T_e']}, final relative "
          f"parameter error {'-' if err is None else format(err, '.3g')} (against "
          f"{result.params['theta_truth']})")
    # Ctrl-C, a plain kill and a closed terminal end the serving; the server is stopped by
    # meshcat_server() (and dies with this process if it is killed outright)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, signal.default_int_handler)
    try:
        return _show(args, result, robot, animate, meshcat_server, scenario.force)
    except KeyboardInterrupt:
        print("\nstopping the Meshcat server", flush=True)
        return 0


def _show(args: argparse.Namespace, result, robot, animate, meshcat_server,  # type: ignore[no-untyped-def]
          environment=None) -> int:
    """Figure, Meshcat scene, saved page, then serve until Ctrl-C (unless --no-wait)."""
    if args.plot:
        from clic_viz.figures import paper_figure

        print(f"wrote {paper_figure(result, args.plot)}")
    with meshcat_server() as vis:
        animate(result, robot, vis, fps=args.fps, speed=args.speed, force_scale=args.force_scale,
                environment=environment)
        if args.save:
            write_text(args.save, vis.static_html())
            print(f"wrote {args.save} (self-contained, open it in any browser)")
        if args.no_wait:  # the server stops on return: its URL would lead nowhere
            if not args.save:
                print("--no-wait: the scene was built and the server stopped; pass "
                      "--save PATH.html to keep the animation as a page")
            return 0
        url = vis.url()
        print(f"Meshcat: {url}  (Animations panel: play / pause / scrub)")
        has_display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
        if has_display or sys.platform in ("darwin", "win32"):
            import webbrowser

            webbrowser.open(url, new=2)
        print("serving; press Ctrl-C to stop", flush=True)
        while True:
            time.sleep(1.0)
