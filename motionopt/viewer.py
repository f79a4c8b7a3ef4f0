"""Show a motion of a robot in meshcat: a self-contained HTML file, or a live local server.

* :func:`write_html` records the motion as a meshcat animation and saves meshcat's
  static page (one file: viewer code, meshes and keyframes; no network needed).
  The page loops the motion in real time, shows the current motion time in a
  corner and frames the robot with the camera.
* :func:`serve` / :class:`LiveViewer` run a meshcat server that listens on
  ``127.0.0.1`` only and play the motion in the browser in real time.

Both draw the robot's visual geometry through Pinocchio's ``MeshcatVisualizer``
(meshes for example-robot-data robots, primitives for URDFs such as the 2-link
arm). A robot without visual geometry is drawn as a stick figure of its joints,
with a warning.

Camera: meshcat 0.3.2 has no ``set_cam_target``/``set_cam_pos`` and its orbit
controls look at the origin. The camera is placed (``/Cameras/default/rotated/<object>``)
so that the robot's extent over the whole motion fills most of the view, and the
robot, grid and axes are shifted together so that the point looked at is the
origin (see :meth:`_Scene.frame_camera`). Same in the page and the live viewer.
"""

from __future__ import annotations

import collections
import contextlib
import html as html_lib
import io
import json
import math
import os
import queue
import subprocess
import sys
import threading
import time
import warnings
import webbrowser
from pathlib import Path

import numpy as np
import pinocchio as pin

from .exceptions import MotionoptError
from .io_utils import atomic_write_text
from .robot import Robot

__all__ = ["LiveViewer", "serve", "write_html"]

_LOOP_REPETITIONS = 1_000_000_000  # "forever" for three.js LoopRepeat
_FOV_Y = math.radians(75.0)  # meshcat's default PerspectiveCamera
_ASPECT = 4.0 / 3.0  # framing assumes a window at least this wide
_FILL = 0.8  # fraction of the view the robot's bounding box may use
_PAGE_BACKGROUND = "linear-gradient(#fbfbfd 0%, #e4e7ec 55%, #c9ced8 100%)"
_ROT_X90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # meshcat's "rotated" camera frame
_ROOT = "robot"  # meshcat node of the robot, under /meshcat

# The meshcat server, with its web server bound to 127.0.0.1 (meshcat 0.3.2 binds
# its ZeroMQ socket to 127.0.0.1 but lets tornado listen on every interface). It
# exits when the process that started it goes away.
_SERVER_CODE = r"""
import os, sys, threading, time
import tornado.web

_listen = tornado.web.Application.listen


def _listen_loopback(self, port, address=None, **kwargs):
    return _listen(self, port, address="127.0.0.1", **kwargs)


tornado.web.Application.listen = _listen_loopback
_parent = os.getppid()


def _watch_parent():
    while True:
        time.sleep(1.0)
        if os.getppid() != _parent:
            os._exit(0)


threading.Thread(target=_watch_parent, daemon=True).start()
sys.argv = sys.argv[:1]
from meshcat.servers.zmqserver import main

main()
"""


# --------------------------------------------------------------------------- public API


def write_html(
    robot: Robot,
    t: np.ndarray,
    q: np.ndarray,
    path: str | Path,
    *,
    loop: bool = True,
    fps: float = 30,
) -> Path:
    """Write a self-contained HTML page that plays the motion ``q(t)`` of ``robot``.

    Args:
        robot: from :func:`motionopt.robot.load_robot`.
        t: ``(T,)`` strictly increasing times [s].
        q: ``(T, nv)`` joint angles/displacements at ``t``.
        path: the ``.html`` file to write (atomically).
        loop: repeat the motion forever (otherwise play once and stop at the end).
        fps: keyframe rate; the motion is resampled (linearly in ``q``) at ``1/fps``
            so that the page plays it in real time.

    Returns:
        ``Path(path)``.

    Raises:
        MotionoptError: bad ``t``/``q``/``fps``, ``path`` cannot be written, or the
            meshcat server could not start.
    """
    t, q = _check_motion(robot, t, q, fps)
    times, qs = _resample(t, q, fps)
    with _Server() as server:
        scene = _Scene(robot, server.zmq_url)
        try:
            scene.frame_camera(qs)
            scene.animate(times, qs, fps=fps, loop=loop)
            page = scene.vis.static_html()
        finally:
            scene.close()
    page = _decorate(page, robot.name, float(t[0]), float(t[-1]), loop)
    try:
        return atomic_write_text(path, page)
    except OSError as exc:
        raise MotionoptError(f"cannot write the viewer page {path}: {exc.strerror or exc}") from None


class LiveViewer:
    """A meshcat server on ``127.0.0.1`` showing one robot (also a context manager).

    Example::

        with LiveViewer(robot) as viewer:
            print(viewer.url)
            viewer.play(t, q)          # the browser plays it in real time, looping
            input("press Enter to stop")

    Attributes:
        url: the page to open in a browser (``http://127.0.0.1:<port>/static/``).
    """

    def __init__(self, robot: Robot, *, open_browser: bool = False) -> None:
        self.robot = robot
        self._server = _Server()
        try:
            self._scene = _Scene(robot, self._server.zmq_url)
        except BaseException:
            self._server.close()
            raise
        self.url = self._server.web_url
        if open_browser:
            webbrowser.open(self.url, new=2)

    @property
    def server_process(self) -> subprocess.Popen:
        """The meshcat server subprocess (for checks; :meth:`close` ends it)."""
        return self._server.proc

    def play(self, t: np.ndarray, q: np.ndarray, *, loop: bool = True, fps: float = 30) -> None:
        """Send the motion; every connected (and later connecting) browser plays it in real time.

        Returns at once: the browser runs the animation (meshcat's "Animations"
        panel in the controls shows the time and has play/pause/reset).
        """
        t, q = _check_motion(self.robot, t, q, fps)
        times, qs = _resample(t, q, fps)
        self._scene.frame_camera(qs)
        self._scene.animate(times, qs, fps=fps, loop=loop)

    def alive(self) -> bool:
        return self._server.proc.poll() is None

    def close(self) -> None:
        """Stop the server (idempotent)."""
        scene = getattr(self, "_scene", None)
        if scene is not None:
            scene.close()
        self._server.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LiveViewer({self.robot.name!r}, url={self.url!r})"


def serve(
    robot: Robot,
    t: np.ndarray,
    q: np.ndarray,
    *,
    open_browser: bool = False,
    loop: bool = True,
) -> str:
    """Play the motion in a live meshcat viewer on ``127.0.0.1`` until Ctrl-C; return its URL.

    Prints the URL (and opens it if ``open_browser``), then blocks while the
    browser plays the motion in real time (looping if ``loop``). Ctrl-C stops the
    server and returns. For use from a program see :class:`LiveViewer`.
    """
    t, q = _check_motion(robot, t, q, 30)
    viewer = LiveViewer(robot)
    try:
        with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C, at any moment, stops cleanly
            viewer.play(t, q, loop=loop)
            print(f"motionopt viewer: {robot.name} at {viewer.url}  (Ctrl-C to stop)", flush=True)
            if open_browser:
                webbrowser.open(viewer.url, new=2)
            while viewer.alive():
                time.sleep(0.2)
            print("motionopt viewer: the meshcat server exited", file=sys.stderr)
    finally:
        viewer.close()
    return viewer.url


# --------------------------------------------------------------------------- motion


def _check_motion(robot: Robot, t, q, fps) -> tuple[np.ndarray, np.ndarray]:
    try:
        t = np.asarray(t, dtype=float)
        q = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MotionoptError(f"viewer: t and q must be numeric arrays ({exc})") from None
    if t.ndim != 1 or t.size == 0:
        raise MotionoptError(f"viewer: t must be a non-empty 1-D array of times, got shape {t.shape}")
    if q.shape != (t.size, robot.nv):
        raise MotionoptError(
            f"viewer: q must have shape (len(t), nv) = ({t.size}, {robot.nv}) for {robot.name!r}, got {q.shape}"
        )
    if not (np.isfinite(t).all() and np.isfinite(q).all()):
        raise MotionoptError("viewer: t and q must be finite (found NaN or inf)")
    if t.size > 1 and not (np.diff(t) > 0).all():
        raise MotionoptError("viewer: t must be strictly increasing")
    try:
        ok = math.isfinite(float(fps)) and float(fps) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise MotionoptError(f"viewer: fps must be a positive number, got {fps!r}")
    return t, q


def _resample(t: np.ndarray, q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Times ``0, 1/fps, …`` (plus the end) relative to ``t[0]``, and ``q`` interpolated there."""
    duration = float(t[-1] - t[0])
    n = math.floor(duration * fps + 1e-9)
    times = np.arange(n + 1) / fps
    if duration - times[-1] > 1e-9:
        times = np.append(times, duration)
    qs = np.stack([np.interp(times + t[0], t, q[:, k]) for k in range(q.shape[1])], axis=-1)
    return times, qs


# --------------------------------------------------------------------------- meshcat scene


class _Scene:
    """A meshcat Visualizer connected to a server, with the robot loaded."""

    def __init__(self, robot: Robot, zmq_url: str) -> None:
        import zmq

        meshcat = _import_meshcat()
        from pinocchio.visualize import MeshcatVisualizer

        self.robot = robot
        visual = robot.visual_model
        if visual is None or visual.ngeoms == 0:
            warnings.warn(
                f"robot {robot.name!r} has no visual geometry (meshes missing?); the viewer draws a stick "
                "figure of its joints",
                stacklevel=3,
            )
            visual = _stick_figure(robot.model)
        self.visual = visual
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL
            self.vis = meshcat.Visualizer(zmq_url=zmq_url)
        self._closed = False
        sock = self.vis.window.zmq_socket
        sock.setsockopt(zmq.RCVTIMEO, 120_000)  # never hang forever on a dead server
        sock.setsockopt(zmq.LINGER, 0)
        self._data = robot.model.createData()
        self._gdata = visual.createData()
        # Background and camera first: a browser receives the scene in this order, and
        # meshes can take a while.
        # meshcat's gradient background texture renders garbled in current browsers (3-byte
        # rows vs. WebGL's 4-byte unpack alignment): hide it; the canvas is transparent and
        # the page behind it shows (white, or the gradient of the HTML file).
        self.vis["/Background"].set_property("visible", False)
        self.frame_camera(robot.neutral()[None])
        self.viz = MeshcatVisualizer(robot.model, None, visual)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            self.viz.initViewer(viewer=self.vis)
            self.viz.loadViewerModel(rootNodeName=_ROOT)
        self.viz.display(robot.to_pinocchio(robot.neutral()))

    def placements(self, q: np.ndarray) -> list[np.ndarray]:
        """4×4 meshcat transforms of every visual geometry at angles ``q`` (nv,)."""
        from pinocchio.visualize.meshcat_visualizer import applyScalingOnHomegeneousTransform

        pin.forwardKinematics(self.robot.model, self._data, self.robot.to_pinocchio(q))
        pin.updateGeometryPlacements(self.robot.model, self._data, self.visual, self._gdata)
        return [
            applyScalingOnHomegeneousTransform(self._gdata.oMg[i].homogeneous, g.meshScale)
            for i, g in enumerate(self.visual.geometryObjects)
        ]

    def animate(self, times: np.ndarray, qs: np.ndarray, *, fps: float, loop: bool) -> None:
        """Send the keyframes ``qs`` at ``times`` [s] as a meshcat animation (played at once)."""
        from meshcat.animation import Animation

        names = [self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in self.visual.geometryObjects]
        if len(times) < 2:  # a single pose: nothing to animate
            for name, T in zip(names, self.placements(qs[0]), strict=True):
                self.vis[name].set_transform(T)
            return
        anim = Animation(default_framerate=fps)
        for tau, q in zip(times, qs, strict=True):
            with anim.at_frame(self.vis, float(tau * fps)) as frame:
                for name, T in zip(names, self.placements(q), strict=True):
                    frame[name].set_transform(T)
        self.vis.set_animation(anim, play=True, repetitions=_LOOP_REPETITIONS if loop else 1)

    def frame_camera(self, qs: np.ndarray) -> None:
        """Aim the camera at the robot over the poses ``qs`` so that it fills the view.

        Meshcat 0.3.2 has no camera target: its orbit controls look at the origin.
        So the scene is shifted instead: the robot (``/meshcat``), the grid and the
        axes are translated together so that the centre of the view is at the origin
        (the displayed scene is unchanged, only where the camera orbits). The camera
        lives in three.js' y-up world (``/Cameras/default/rotated`` undoes meshcat's
        turn of the scene to z-up).
        """
        target, position = _frame(self.sample_points(qs))
        shift = np.eye(4)
        shift[:3, 3] = -target
        for node in ("/meshcat", "/Grid", "/Axes"):
            self.vis[node].set_transform(shift)
        rotated = np.eye(4)
        rotated[:3, :3] = _ROT_X90
        self.vis["/Cameras/default"].set_transform(np.eye(4))
        self.vis["/Cameras/default/rotated"].set_transform(rotated)
        local = _ROT_X90.T @ (position - target)
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [float(x) for x in local])

    def sample_points(self, qs: np.ndarray, max_samples: int = 64) -> np.ndarray:
        """``(N, 3)`` points whose hull holds the robot over the poses ``qs``.

        The corners of every visual geometry's bounding box, and every frame origin
        (the only points left where a geometry has no bounding box).
        """
        model = self.robot.model
        corners = []
        for g in self.visual.geometryObjects:
            try:
                g.geometry.computeLocalAABB()
                box = g.geometry.aabb_local
                lo, hi = np.array(box.min_, dtype=float), np.array(box.max_, dtype=float)
                if np.isfinite(lo).all() and np.isfinite(hi).all() and (hi >= lo).all():
                    corners.append(_box_corners(lo, hi))
                    continue
            except Exception:
                pass
            corners.append(np.zeros((1, 3)))
        idx = np.unique(np.linspace(0, len(qs) - 1, min(len(qs), max_samples)).round().astype(int))
        points = []
        for i in idx:
            pin.forwardKinematics(model, self._data, self.robot.to_pinocchio(qs[i]))
            pin.updateFramePlacements(model, self._data)
            pin.updateGeometryPlacements(model, self._data, self.visual, self._gdata)
            points.append(np.array([self._data.oMf[f].translation for f in range(model.nframes)]))
            for k, c in enumerate(corners):
                M = self._gdata.oMg[k]
                points.append(c @ M.rotation.T + M.translation)
        return np.concatenate(points)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.vis.window.zmq_socket.close(linger=0)


def _box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array([[(lo, hi)[b >> k & 1][k] for k in range(3)] for b in range(8)])


def _frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera target and position (z-up world) from which all ``points`` are in view.

    The view is from the side across the thinner horizontal extent of the points
    (a planar arm is seen face-on), turned 30° about the vertical and looking 25°
    down. The camera is the closest one, for that view direction, whose view holds
    the points within ``_FILL`` of its half-widths; the target is on its axis, at
    the depth of the centre of the points' bounding box.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = hi - lo
    base = np.array([0.0, -1.0, 0.0]) if extent[1] <= extent[0] else np.array([1.0, 0.0, 0.0])
    az, el = math.radians(30.0), math.radians(25.0)
    rz = np.array([[math.cos(az), -math.sin(az), 0.0], [math.sin(az), math.cos(az), 0.0], [0.0, 0.0, 1.0]])
    fwd = -((rz @ base) * math.cos(el) + np.array([0.0, 0.0, math.sin(el)]))  # unit, camera → target
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    ky = math.tan(_FOV_Y / 2) * _FILL
    kx = ky * _ASPECT
    # p is in view from P iff |(p - P)·right| <= kx (p - P)·fwd and |(p - P)·up| <= ky (p - P)·fwd:
    # four half-spaces for P, each bounded by one extreme point.
    a1, a2 = (points @ (kx * fwd - right)).min(), (points @ (kx * fwd + right)).min()
    b1, b2 = (points @ (ky * fwd - up)).min(), (points @ (ky * fwd + up)).min()
    c = min((a1 + a2) / (2 * kx), (b1 + b2) / (2 * ky))
    position = (a2 - a1) / 2 * right + (b2 - b1) / 2 * up + c * fwd
    depth = max(float(((lo + hi) / 2 - position) @ fwd), 0.1)
    return position + depth * fwd, position


def _stick_figure(model: pin.Model) -> pin.GeometryModel:
    """Spheres at the joints and cylinders along the links, for a robot without visuals."""
    import coal

    size = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints))
    size += sum(float(np.linalg.norm(f.placement.translation)) for f in model.frames if f.type != pin.JOINT)
    radius = float(np.clip(0.03 * max(size, 0.1), 0.005, 0.05))
    geom = pin.GeometryModel()

    def add(name, joint, placement, shape, color):
        obj = pin.GeometryObject(name, joint, placement, shape)
        obj.meshColor = np.array(color, dtype=float)
        geom.addGeometryObject(obj)

    def segment(name, joint, end):
        length = float(np.linalg.norm(end))
        if length < 1e-6:
            return
        rot = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), end / length).toRotationMatrix()
        add(name, joint, pin.SE3(rot, end / 2), coal.Cylinder(radius * 0.6, length), (0.9, 0.5, 0.1, 1.0))

    for j in range(1, model.njoints):
        add(f"joint_{j}", j, pin.SE3.Identity(), coal.Sphere(radius), (0.25, 0.25, 0.3, 1.0))
        segment(f"link_{j}", model.parents[j], model.jointPlacements[j].translation)
    ends = set()
    for i, f in enumerate(model.frames):
        end = (f.parentJoint, *np.round(f.placement.translation, 9))
        if f.type != pin.JOINT and f.parentJoint > 0 and end not in ends:
            ends.add(end)
            segment(f"frame_{i}", f.parentJoint, f.placement.translation)
    return geom


# --------------------------------------------------------------------------- HTML page


def _decorate(page: str, name: str, t0: float, tf: float, loop: bool) -> str:
    """Title, background, and a clock overlay showing the current motion time."""
    label = f"{name}: t = {t0:.2f} … {tf:.2f} s" + (", looping" if loop else "")
    title = f"{name} — motion {t0:.2f} … {tf:.2f} s (motionopt)"
    config = json.dumps({"name": name, "t0": t0, "tf": tf, "loop": loop})
    config = config.replace("</", "<\\/")
    overlay = f"""
<div id="motionopt-clock" style="position:absolute;left:10px;top:10px;z-index:10;padding:5px 9px;
 font:15px/1.3 ui-monospace,Menlo,Consolas,monospace;color:#fff;background:rgba(20,24,32,0.72);
 border-radius:4px;pointer-events:none;white-space:pre">{html_lib.escape(label)}</div>
<script>
(function () {{
  var cfg = {config};
  var el = document.getElementById("motionopt-clock");
  function tick() {{
    var a = (typeof viewer !== "undefined") ? viewer.animator : null;
    var s = (a && a.duration > 0) ? Math.max(0, Math.min(a.time, a.duration)) : 0;
    var state = "";
    if (a && a.duration > 0) {{
      state = a.playing ? (cfg.loop ? "  \\u27f3" : "") : (s >= a.duration - 1e-6 ? "  (end)" : "  (paused)");
    }}
    el.textContent = cfg.name + ": t = " + (cfg.t0 + s).toFixed(2) + " s / " + cfg.tf.toFixed(2) + " s" + state;
    window.requestAnimationFrame(tick);
  }}
  tick();
}})();
</script>
"""
    overlay = f"<style>body {{ background: {_PAGE_BACKGROUND}; }}</style>" + overlay
    page = page.replace("<title>MeshCat</title>", f"<title>{html_lib.escape(title)}</title>", 1)
    i = page.rfind("</body>")
    if i < 0:
        return page + overlay
    return page[:i] + overlay + page[i:]


# --------------------------------------------------------------------------- server process


def _import_meshcat():
    with warnings.catch_warnings():  # meshcat 0.3.2 imports the deprecated zmq.eventloop.ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.animation
    return meshcat


class _Server:
    """``meshcat.servers.zmqserver`` in a subprocess, listening on 127.0.0.1 only."""

    def __init__(self, timeout: float = 30.0) -> None:
        meshcat = _import_meshcat()
        env = dict(os.environ)  # as meshcat does: find meshcat even if it was put on sys.path by hand
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(Path(meshcat.__file__).parents[1]), env.get("PYTHONPATH", "")) if p
        )
        self.proc = subprocess.Popen(
            [sys.executable, "-u", "-c", _SERVER_CODE],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # a Ctrl-C in the terminal reaches us, and we stop the server
        )
        self._lines: queue.Queue[str | None] = queue.Queue()
        self._tail: collections.deque[str] = collections.deque(maxlen=20)
        self._started = False
        self._drainer = threading.Thread(target=self._drain, daemon=True)
        self._drainer.start()
        urls: dict[str, str] = {}
        deadline = time.monotonic() + timeout
        try:
            while len(urls) < 2:
                try:
                    line = self._lines.get(timeout=max(deadline - time.monotonic(), 0.01))
                except queue.Empty:
                    raise MotionoptError(f"the meshcat server did not start within {timeout:.0f} s") from None
                if line is None:
                    self.proc.wait()
                    tail = " | ".join(self._tail)
                    raise MotionoptError(f"the meshcat server exited (code {self.proc.returncode}): {tail}")
                for key in ("zmq_url", "web_url"):
                    if line.startswith(key + "="):
                        urls[key] = line[len(key) + 1 :]
        except BaseException:
            self.close()
            raise
        self._started = True
        self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]

    def _drain(self) -> None:
        for raw in self.proc.stdout:
            line = raw.decode("utf-8", "replace").strip()
            self._tail.append(line)
            if not self._started:
                self._lines.put(line)
        self._lines.put(None)
        self.proc.stdout.close()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._drainer.join(timeout=2)

    def __enter__(self) -> _Server:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
