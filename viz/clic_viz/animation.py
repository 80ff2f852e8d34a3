"""Meshcat animation of a closed-loop run: links, ghosts, interaction force, path of P.

``animate(result, robot)`` draws

* the robot with its URDF visual geometry and colours, posed at q(t) (passive links and the
  closure joint follow, solved by the robot's closure solver);
* translucent ghosts at the reference q_r(t) (cyan) and the desired q_d(t) (grey);
* the interaction force f_e(t) as an arrow at the force frame, ``force_scale`` metres per
  newton (default 2 cm/N), green while the interaction term encourages the motion
  (||beta|| < ||tau_e|| / 2, i.e. beta ~ 0) and red while it suppresses it (beta ~ tau_e);
  controllers without beta show it red (tau_e is fully compensated);
* the path of the force frame over the whole run (orange line) and a marker on it.

Playback runs in real time (``speed`` x) with Meshcat's animation controls; the camera looks
down on the robot.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from clic.model import Robot
from clic.sim import Result

from ._deps import require
from .scene import Arrow, RobotGeometry

__all__ = ["FORCE_SCALE", "animate", "frame_times"]

#: [m/N] default arrow length per newton of interaction force
FORCE_SCALE = 0.02
ENCOURAGE_RGB = 0x22BB44
SUPPRESS_RGB = 0xDD2222
PATH_RGB = 0xFF8800


def frame_times(t_end: float, fps: float, speed: float) -> np.ndarray:
    """Simulation times [s] shown by the animation frames (``fps`` frames per wall second)."""
    count = int(np.floor(t_end * fps / speed + 1e-9)) + 1
    return np.arange(count) * speed / fps


def _encourages(result: Result, k: int) -> bool:
    beta = result.series.get("beta")
    if beta is None:
        return False
    tau = float(np.linalg.norm(result.tau_e[k]))
    return tau > 1e-12 and float(np.linalg.norm(beta[k])) < 0.5 * tau


def animate(result: Result, robot: Robot, vis=None, *, fps: float = 30.0, speed: float = 1.0,  # type: ignore[no-untyped-def]
            force_scale: float = FORCE_SCALE, frame: str | None = None, ghosts: bool = True,
            play: bool = True):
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

    """
    meshcat = require("meshcat")
    g = require("meshcat.geometry")
    anim_mod = require("meshcat.animation")
    tf = require("meshcat.transformations")
    if not (fps > 0 and speed > 0 and force_scale > 0):
        raise ValueError(f"fps={fps}, speed={speed}, force_scale={force_scale} must be > 0")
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
    arrows = None
    if frame is not None:
        fmax = float(np.max(np.linalg.norm(f_e, axis=1))) if f_e.size else 0.0
        arrows = (Arrow(root["force/encourage"], ENCOURAGE_RGB, max(fmax * force_scale, 0.05)),
                  Arrow(root["force/suppress"], SUPPRESS_RGB, max(fmax * force_scale, 0.05)))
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
                for node, T in on.poses(p, force_scale * f_e[k]):
                    fr[prefix_on][node].set_transform(T)
                for node, T in off.hidden():
                    fr[prefix_off][node].set_transform(T)
                fr["marker"].set_transform(tf.translation_matrix(p))
    vis.set_animation(anim, play=play, repetitions=0)
    _top_view(vis, root, result, body.robot, frame)
    return vis


def _top_view(vis, root, result: Result, robot: Robot, frame: str | None) -> None:  # type: ignore[no-untyped-def]
    """Camera framing the robot: straight above a planar robot, oblique above a 3-D arm.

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
        position = [0.0, 0.8 * span + 0.2, 1e-3]
    else:  # 3-D arm: look down at 45 degrees onto the middle of the robot
        root.set_transform(tf.translation_matrix(-centre))
        d = 0.55 * max(span, height) + 0.2
        position = [d, 0.8 * d, d]
    vis["/Cameras/default/rotated/<object>"].set_property("position", position)
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", [0.97, 0.97, 0.98])
    vis["/Background"].set_property("bottom_color", [0.85, 0.87, 0.90])
