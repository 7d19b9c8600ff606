"""The ``[perception]`` table of a scenario: camera on or off and the camera's settings.

::

    [perception]
    camera = "on"          # "on" | "off" (default "off"; "on" needs the `vision` extra)
    width = 160            # [px] > 0
    height = 120           # [px] > 0
    hfov_deg = 90.0        # (0, 180)
    fps = 30.0             # [Hz] > 0
    noise_sigma = 2.0      # [gray levels] >= 0
    delay = 0.0            # [s] >= 0: video latency, frame taken -> frame at the detector
    margin = 0.3           # [m] >= 0: added to every perceived sphere's radius for the guidance

Bad values raise :class:`~flocking.scenarios.ScenarioError` with one line naming the source,
the key and the allowed range, before anything runs (the command line prints it as
``flocking: error: ...`` and exits 2). A formation scenario's ``[perception]`` table
(:mod:`flocking.formation.scenario`); ``camera = "on"`` closes the loop in the simulator.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass, field
from typing import Any

from flocking.perception.camera import CameraError, CameraSpec
from flocking.scenarios.schema import ScenarioError, TableReader

KEYS = {"camera", "width", "height", "hfov_deg", "fps", "noise_sigma", "delay", "margin"}


@dataclass(frozen=True)
class PerceptionTable:
    """``[perception]``, resolved.

    Attributes
    ----------
    camera : {"on", "off"}
        "on": a camera on every vehicle, and the guidance avoids only the spheres the detector
        reports (needs the ``vision`` extra).
    spec : CameraSpec
        The camera (``width``, ``height``, ``hfov_deg``, ``fps``, ``noise_sigma``).
    delay : float, [s]
        Video latency: a frame reaches the detector this long after it was taken (>= 0).
    margin : float, [m]
        Added to the radius of every sphere the cameras report before the guidance sees it
        (>= 0): the detector's centre error, spent on the safe side.
    """

    camera: str = "off"
    spec: CameraSpec = field(default_factory=CameraSpec)
    delay: float = 0.0
    margin: float = 0.3

    def to_dict(self) -> dict[str, Any]:
        """The table as it would be written back to a scenario file."""
        s = self.spec
        return {"camera": self.camera, "width": s.width, "height": s.height,
                "hfov_deg": s.hfov_deg, "fps": s.fps, "noise_sigma": s.noise_sigma,
                "delay": self.delay, "margin": self.margin}  # fmt: skip


def vision_available() -> bool:
    """Whether OpenCV (the ``vision`` extra) can be imported."""
    return importlib.util.find_spec("cv2") is not None


def read_perception(d: Any, source: str, *, vision: bool | None = None) -> PerceptionTable:
    """Validate a ``[perception]`` table.

    Parameters
    ----------
    d : dict
        The table as read from TOML.
    source : str
        Named first in every error (a file name).
    vision : bool, optional
        Whether the ``vision`` extra is installed (default: look).
    """
    rd = TableReader(source)
    t = rd.table(d, "perception", KEYS)
    camera = rd.string(t, "camera", "perception.camera", "off", choices=("on", "off"))
    dflt = CameraSpec()
    kw = {
        "width": rd.integer(t, "width", "perception.width", dflt.width),
        "height": rd.integer(t, "height", "perception.height", dflt.height),
        "hfov_deg": rd.number(t, "hfov_deg", "perception.hfov_deg", dflt.hfov_deg),
        "fps": rd.number(t, "fps", "perception.fps", dflt.fps),
        "noise_sigma": rd.number(t, "noise_sigma", "perception.noise_sigma", dflt.noise_sigma),
    }
    delay = rd.number(t, "delay", "perception.delay", 0.0, nonneg=True)
    margin = rd.number(t, "margin", "perception.margin", 0.3, nonneg=True)
    try:
        spec = CameraSpec(**kw)
    except CameraError as exc:
        raise ScenarioError(f"{source}: perception.{exc}") from None
    if camera == "on" and not (vision_available() if vision is None else vision):
        raise rd.fail(
            "perception.camera",
            "\"on\" needs OpenCV: install the vision extra (pip install 'flocking[vision]')",
        )
    return PerceptionTable(camera, spec, delay, margin)


__all__ = ["KEYS", "PerceptionTable", "read_perception", "vision_available"]
