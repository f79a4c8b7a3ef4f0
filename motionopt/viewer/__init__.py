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

The camera frames the volume the robot sweeps over the whole motion, centred in the view
(:func:`~motionopt.viewer.kinematics.frame_swept_volume`); the same in the page and the live
viewer.

Modules: :mod:`.motion` (checks, keyframes), :mod:`.kinematics` (placements, stick figure,
camera; no meshcat), :mod:`.scene` (the meshcat scene), :mod:`.page` (the HTML file),
:mod:`.live` (the live viewer), :mod:`.server` (the meshcat server process).
"""

from .kinematics import Poses, frame_swept_volume, stick_figure
from .live import LiveViewer, serve
from .motion import keyframe_times
from .page import write_html

__all__ = ["LiveViewer", "Poses", "frame_swept_volume", "keyframe_times", "serve", "stick_figure", "write_html"]
