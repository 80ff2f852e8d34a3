"""Meshcat animation of a closed-loop run: links, ghosts, interaction force, path of P.

``animate(result, robot)`` draws

* the robot with its URDF visual geometry and colours, posed at q(t) (passive links and the
  closure joint follow, solved by the robot's closure solver);
* translucent ghosts at the reference q_r(t) (cyan) and the desired q_d(t) (grey);
* the interaction force f_e(t) as an arrow at the force frame, ``force_scale`` metres per
  newton (default 2 cm/N), green while the interaction term encourages the motion
  (||beta|| < ||tau_e|| / 2, i.e. beta ~ 0) and red while it suppresses it (beta ~ tau_e);
  controllers without beta show it red (tau_e is fully compensated);
* the path of the force frame over the whole run (orange line) and a marker on it;
* with ``environment``: each of its walls (:class:`clic.world.environments.Wall`) as a translucent grey
  board whose free-space face lies on the wall's plane (for a planar robot, a strip a few
  centimetres across the robot's plane, so that the view from above is not distorted); the
  force arrow then pushes on the force frame (its head at the frame, its tail in the wall)
  instead of starting there, so that it is not hidden in the link that touches the wall;
* when the force sensor's reading ``f_e_meas`` differs from f_e (sensors on: noise, filter,
  delay), the measured force as a thinner blue arrow beside the true one (same scale).

Playback runs in real time (``speed`` x) with Meshcat's animation controls; the camera looks
down on the robot (a 3-D arm with walls: from the side, a bit above the contact).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from clic.errors import InvalidGainError
from clic.model.state import Robot
from clic.sim.simulator import Result
from clic.util.arguments import positive

from ._deps import require
from .scene import Arrow, RobotGeometry, draw_wall

__all__ = ["FORCE_SCALE", "MAX_ARROW", "MAX_FRAMES", "animate", "check_frames", "frame_times"]

#: [m/N] default arrow length per newton of interaction force
FORCE_SCALE = 0.02
ENCOURAGE_RGB = 0x22BB44
SUPPRESS_RGB = 0xDD2222
PATH_RGB = 0xFF8800
MEASURED_RGB = 0x2266DD
#: [m] shaft radius of the true-force arrow and of the measured-force arrow
FORCE_RADIUS, MEASURED_RADIUS = 0.01, 0.005
#: [m] side and thickness of a wall's board (thick enough to show edge-on from above)
WALL_SIZE, WALL_THICKNESS = 0.6, 0.02
#: [m] extent of a wall across a planar robot's plane
WALL_STRIP = 0.04


#: the most animation frames a page holds (11 min at 30 fps; the 18 s five-bar's 541 weigh 4 MB)
MAX_FRAMES = 20_000
#: [m] the longest force arrow drawn (it is built of pieces of a few centimetres each)
MAX_ARROW = 10.0


def check_frames(t_end: float, fps: float, speed: float) -> int:
    """How many frames an animation of ``t_end`` s has, refused beyond MAX_FRAMES.

    Raises:
        InvalidGainError: naming the count, the limit and the options that set it.

    """
    for name, value in (("duration", t_end), ("fps", fps), ("speed", speed)):
        positive(name, value, allow_zero=name == "duration")
    count = t_end * fps / speed + 1
    if not count <= MAX_FRAMES:
        raise InvalidGainError(
            f"the animation would have {count:.4g} frames ({t_end:g} s at {fps:g} frames per "
            f"second, speed {speed:g}), more than the {MAX_FRAMES} a page can hold: lower --fps "
            "or --duration, or raise --speed")
    return int(np.floor(t_end * fps / speed + 1e-9)) + 1


def frame_times(t_end: float, fps: float, speed: float) -> np.ndarray:
    """Simulation times [s] shown by the animation frames (``fps`` frames per wall second)."""
    return np.arange(check_frames(t_end, fps, speed)) * speed / fps


def _arrow_length(fmax: float, force_scale: float, what: str) -> float:
    """[m] the longest arrow of forces up to ``fmax`` [N], refused beyond MAX_ARROW."""
    length = fmax * force_scale
    if not length <= MAX_ARROW:
        raise InvalidGainError(f"the {what} arrow would be {length:.3g} m long ({fmax:.3g} N at "
                               f"{force_scale:g} m/N), more than the {MAX_ARROW:g} m the scene "
                               "draws: lower --force-scale")
    return max(length, 0.05)


def _encourages(result: Result, k: int) -> bool:
    beta = result.series.get("beta")
    if beta is None:
        return False
    tau = float(np.linalg.norm(result.tau_e[k]))
    return tau > 1e-12 and float(np.linalg.norm(beta[k])) < 0.5 * tau


def animate(result: Result, robot: Robot, vis=None, *, fps: float = 30.0, speed: float = 1.0,  # type: ignore[no-untyped-def]
            force_scale: float = FORCE_SCALE, frame: str | None = None, ghosts: bool = True,
            play: bool = True, environment=None):
    """Load the scene and the animation of ``result`` into Meshcat; returns the visualizer.

    Args:
        result: a simulated run (``q``, ``q_r``, ``q_d``, ``f_e`` ... series).
        robot: the robot it ran on (a model instance of its own is fine).
        vis: a ``meshcat.Visualizer``; a new one (with its server on 127.0.0.1) by default.
        fps: animation frames per second of playback.
        speed: playback speed (2 = twice real time).
        force_scale: [m/N] arrow length per newton.
        frame: frame of the force arrow and path (default: the run's force frame).
        ghosts: draw the q_r and q_d ghosts.
        play: start playing when the page opens.
        environment: the run's environment (``Scenario.force``): its ``walls`` are drawn;
            None or a force profile (no walls) draws none.

    """
    meshcat = require("meshcat")
    g = require("meshcat.geometry")
    anim_mod = require("meshcat.animation")
    tf = require("meshcat.transformations")
    if not (np.isfinite([fps, speed, force_scale]).all() and fps > 0 and speed > 0
            and force_scale > 0):
        raise InvalidGainError(f"fps={fps}, speed={speed}, force_scale={force_scale} must be "
                               "finite and > 0")
    frame = frame or result.params.get("frame")
    vis = vis if vis is not None else meshcat.Visualizer()
    vis.delete()
    root = vis["clic"]  # everything, shifted so that the workspace centre is under the camera
    body = RobotGeometry(robot, root["robot"])
    layers = [("robot", body, result.q)]
    if ghosts:
        layers.append(("ghost_r", RobotGeometry(robot.clone(), root["ghost_r"], 0.3,
                                                (0.2, 0.8, 0.9), detail="ghost"), result.q_r))
        layers.append(("ghost_d", RobotGeometry(robot.clone(), root["ghost_d"], 0.22,
                                                (0.6, 0.6, 0.6), detail="ghost"), result.q_d))
    t = result.t
    times = frame_times(float(t[-1]), fps, speed)
    idx = np.clip(np.searchsorted(t, times - 1e-9), 0, t.size - 1)
    f_e = result.f_e
    walls = tuple(getattr(environment, "walls", ()) or ())
    planar = _planar(result)
    for j, wall in enumerate(walls):
        side = _wall_side(wall.point, wall.normal)
        across = WALL_STRIP if planar and abs(float(wall.normal[2])) < 0.9 else side
        draw_wall(root[f"walls/wall{j}"], wall.point, wall.normal, (side, across),
                  WALL_THICKNESS)
    push = bool(walls)  # arrows end at the frame: the wall pushes on it
    f_meas = result.series.get("f_e_meas")
    if f_meas is not None and (f_meas.shape != f_e.shape or np.array_equal(f_meas, f_e)):
        f_meas = None  # exact sensing: the reading is f_e itself
    arrows = measured = None
    if frame is not None:
        fmax = float(np.max(np.linalg.norm(f_e, axis=1))) if f_e.size else 0.0
        length = _arrow_length(fmax, force_scale, "force")
        arrows = (Arrow(root["force/encourage"], ENCOURAGE_RGB, length),
                  Arrow(root["force/suppress"], SUPPRESS_RGB, length))
        if f_meas is not None:
            mmax = float(np.max(np.linalg.norm(f_meas, axis=1))) if f_meas.size else 0.0
            measured = Arrow(root["force/measured"], MEASURED_RGB,
                             _arrow_length(mmax, force_scale, "measured force"),
                             radius=MEASURED_RADIUS)
        tracer = robot.clone()
        path = np.array([tracer.frame_position(q, frame) for q in result.q[:: max(1, t.size // 2000)]])
        root["path"].set_object(g.Line(g.PointsGeometry(path.T.astype(np.float32)),
                                       g.LineBasicMaterial(color=PATH_RGB, linewidth=2)))
        root["marker"].set_object(g.Sphere(0.012), g.MeshLambertMaterial(color=PATH_RGB))
    anim = anim_mod.Animation(default_framerate=fps)
    for frame_no, k in enumerate(idx):
        with anim.at_frame(root, frame_no) as fr:
            for name, geom, series in layers:
                x = geom.robot.full_configuration(series[k])
                for node, T in geom.poses(x):
                    fr[name][node].set_transform(T)
            if arrows is not None:
                p = body.robot.frame_position(result.q[k], frame)
                on, off = (arrows[0], arrows[1]) if _encourages(result, k) else (arrows[1], arrows[0])
                prefix_on = "force/encourage" if on is arrows[0] else "force/suppress"
                prefix_off = "force/suppress" if on is arrows[0] else "force/encourage"
                vec = force_scale * f_e[k]
                for node, T in on.poses(p - vec if push else p, vec):
                    fr[prefix_on][node].set_transform(T)
                for node, T in off.hidden():
                    fr[prefix_off][node].set_transform(T)
                if measured is not None and f_meas is not None:
                    offset = _beside(f_e[k], planar=planar)
                    mvec = force_scale * f_meas[k]
                    for node, T in measured.poses(p + offset - (mvec if push else 0.0), mvec):
                        fr["force/measured"][node].set_transform(T)
                fr["marker"].set_transform(tf.translation_matrix(p))
    vis.set_animation(anim, play=play, repetitions=0)
    _top_view(vis, root, result, body.robot, frame, side_view=bool(walls))
    return vis


def _wall_side(point: NDArray, normal: NDArray) -> float:
    """[m] side of a wall's board: WALL_SIZE, or less to keep the robot's base clear.

    The board stays 10 cm clear of the robot's base (the world origin, seen in the wall's
    plane), and is at least half WALL_SIZE.
    """
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    r = -np.asarray(point, dtype=float)
    in_plane = float(np.linalg.norm(r - (r @ n) * n))
    return float(np.clip(2 * (in_plane - 0.1), WALL_SIZE / 2, WALL_SIZE))


def _planar(result: Result) -> bool:
    """Whether the force frame stays in a plane z = const (a planar mechanism)."""
    p = result.series.get("p_frame")
    return p is None or p.size == 0 or float(np.ptp(p[:, 2])) < 1e-9


def _beside(force: NDArray[np.float64], planar: bool) -> NDArray[np.float64]:
    """[m] offset of the measured-force arrow from the true one: sideways, clear of its head.

    In the plane of a planar robot (perpendicular to the force), else along world y (across
    the side view) unless the force is along y (then world z).
    """
    gap = 2.5 * FORCE_RADIUS + 2 * MEASURED_RADIUS
    if planar:
        n = float(np.hypot(force[0], force[1]))
        return gap * (np.array([-force[1], force[0], 0.0]) / n if n > 1e-9 else np.array([0.0, 1.0, 0]))
    d = np.array([0.0, 1.0, 0.0])
    f = float(np.linalg.norm(force))
    if f > 1e-9 and abs(force[1]) > 0.9 * f:
        d = np.array([0.0, 0.0, 1.0])
    return gap * d


def _top_view(vis, root, result: Result, robot: Robot, frame: str | None,  # type: ignore[no-untyped-def]
              side_view: bool = False) -> None:
    """Camera framing the robot: straight above a planar robot, oblique above a 3-D arm.

    With ``side_view`` (walls drawn), a 3-D arm is seen from the side (world -y), a bit above
    its lowest point, so that a table under the tool shows as a board and the arrow stands
    on it.

    The orbit controls always aim at the origin, so the scene is shifted instead of the camera
    (Meshcat's camera frame has y up). Light background, no grid.
    """
    tf = require("meshcat.transformations")
    bodies = [f.name for f in robot.model.frames if f.type == pin.FrameType.BODY]
    pts = [np.zeros(3)]
    for q in result.q[:: max(1, result.t.size // 20)]:
        pts += [robot.frame_position(q, b) for b in bodies]
        if frame:
            pts.append(robot.frame_position(q, frame))
    lo, hi = np.min(pts, axis=0), np.max(pts, axis=0)
    centre = (lo + hi) / 2
    span = float(np.max(hi[:2] - lo[:2])) + 0.3
    height = float(hi[2] - lo[2])
    if height < 0.3:  # planar robot: look straight down
        root.set_transform(tf.translation_matrix([-centre[0], -centre[1], 0.0]))
        position = [0.0, (0.6 if side_view else 0.8) * span + 0.2, 1e-3]  # walls: a bit closer
    elif side_view:  # 3-D arm at a wall: from the side, a bit above
        root.set_transform(tf.translation_matrix(-centre))
        d = 0.6 * max(span, height) + 0.2
        position = [0.35 * d, 0.3 * d, d]  # camera frame: y up, z towards the viewer (world -y)
    else:  # 3-D arm: look down at 45 degrees onto the middle of the robot
        root.set_transform(tf.translation_matrix(-centre))
        d = 0.55 * max(span, height) + 0.2
        position = [d, 0.8 * d, d]
    vis["/Cameras/default/rotated/<object>"].set_property("position", position)
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", [0.97, 0.97, 0.98])
    vis["/Background"].set_property("bottom_color", [0.85, 0.87, 0.90])
