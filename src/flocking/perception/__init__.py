"""Obstacles seen with one camera (issue 19; the paper's Sec. 5.3 names optical flow and image
entropy): a simulated pinhole camera with a numpy ray caster, and a detector of spheres from
the images and the vehicle's own pose and velocity.

A room below :mod:`flocking.formation`, beside :mod:`flocking.quad`: it imports from
``flocking.quad``, ``flocking.core``, ``flocking.model.obstacles`` and ``flocking.scenarios`` only.
The detector needs the ``vision`` extra (OpenCV); the camera and renderer need numpy only.
"""

from flocking.perception.camera import CameraError, CameraSpec, camera_to_world, project
from flocking.perception.render import Frame, Renderer
from flocking.perception.scene import Scene

__all__ = ["CameraError", "CameraSpec", "Frame", "Renderer", "Scene", "camera_to_world", "project"]
