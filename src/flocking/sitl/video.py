"""The simulated vehicles' cameras and video transmitters (``flocking sitl --camera``).

Every vehicle carries the camera of :mod:`flocking.perception` (pinhole on the body's +x):
at the camera's rate in mission time, the physics loop of
:class:`~flocking.sitl.sim_vehicle.SimFleet` hands :meth:`SimVideo.tick` the fleet's true
state, and every vehicle's frame is rendered (all at once,
:meth:`~flocking.perception.render.Renderer.render_many`), posed by the vehicle's true
position and attitude at that time, stamped with its ``time_boot_ms`` (the simulated time in
ms, as its telemetry is) and sent on its own UDP port in the encoding of
:mod:`flocking.mavlink.video`. Frames are due at ``k / fps`` of mission time; a physics step
(``dt``) that passes one or more due times renders one frame, at the step's time.

The attitude given to the renderer is the vehicle's FLU body -> room quaternion, rebuilt
from the readout's roll, pitch (ArduPilot's FRD sense) and room heading,
``q = yaw(heading) pitch(y, -pitch) roll(x, roll)``, the inverse of the readout's Euler
angles (:func:`flocking.sitl.quad_plant.euler_frd`).

A transmitter can be switched off per vehicle (:attr:`SimVideo.sending`): a stalled video
link, for the station's stall policy.
"""

from __future__ import annotations

import socket

import numpy as np

from flocking.mavlink import video
from flocking.perception.camera import CameraSpec
from flocking.perception.render import Renderer
from flocking.perception.scene import Scene
from flocking.quad import rotation


def world_spheres(spec: str, source: str) -> list[tuple[tuple[float, float, float], float]]:
    """The ``[[obstacles.spheres]]`` of a built-in formation scenario or of a TOML file (a
    scenario or a station mission): ``(centre (x, y, z) [m], radius [m])`` each.

    Raises
    ------
    ScenarioError
        One line naming ``source`` and the key (a file that is not a regular TOML file, a
        sphere without a finite centre or a positive radius).
    """
    from pathlib import Path

    from flocking.formation.builtin_scenarios import builtin_formations, load_formation
    from flocking.scenarios.schema import ScenarioError, TableReader
    from flocking.scenarios.toml_io import read_toml

    if spec in builtin_formations():
        return [(tuple(c), float(r)) for c, r in load_formation(spec).spheres]
    path = Path(spec)
    if not path.exists() and not path.is_symlink():
        raise ScenarioError(
            f"{source}: {spec}: neither a file nor a built-in formation "
            f"({', '.join(builtin_formations())})"
        )
    try:
        d = read_toml(path)
    except ScenarioError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    rd = TableReader(source)
    o = d.get("obstacles", {})
    if not isinstance(o, dict):
        raise rd.fail("obstacles", "must be a table")
    raw = o.get("spheres", [])
    if not isinstance(raw, list) or not all(isinstance(x, dict) for x in raw):
        raise rd.fail("obstacles.spheres", "must be an array of tables ([[obstacles.spheres]])")
    out = []
    for k, sph in enumerate(raw):
        path_k = f"obstacles.spheres[{k}]"
        rd.table(sph, path_k, {"center", "radius"})
        c = rd.vector(sph, "center", f"{path_k}.center", 3)
        r = rd.number(sph, "radius", f"{path_k}.radius", positive=True)
        out.append((tuple(float(x) for x in c), float(r)))
    return out


def attitude_of(euler: np.ndarray) -> np.ndarray:
    """FLU body -> room quaternions (n, 4) from roll, pitch (FRD) and room heading (n, 3)
    [rad] (module docstring)."""
    e = np.asarray(euler, dtype=float).reshape(-1, 3)
    n = e.shape[0]
    ex = np.broadcast_to([1.0, 0.0, 0.0], (n, 3))
    ey = np.broadcast_to([0.0, 1.0, 0.0], (n, 3))
    q = rotation.multiply(
        rotation.from_axis_angle(ey, -e[:, 1]), rotation.from_axis_angle(ex, e[:, 0])
    )
    return rotation.multiply(rotation.from_yaw(e[:, 2]), q)


class SimVideo:
    """One camera and one video transmitter per simulated vehicle.

    Parameters
    ----------
    spec : CameraSpec
    scene : Scene
        The true room and spheres the cameras see.
    targets : list of (host, port)
        Where each vehicle's frames go, in the fleet's vehicle order.
    sysids : list of int
        Each vehicle's system id (in every datagram).
    rng : numpy.random.Generator
        The cameras' gray noise.
    """

    def __init__(
        self,
        spec: CameraSpec,
        scene: Scene,
        targets: list[tuple[str, int]],
        sysids: list[int],
        rng: np.random.Generator,
    ) -> None:
        if len(targets) != len(sysids):
            raise ValueError(f"{len(targets)} video targets for {len(sysids)} vehicles")
        self.spec = spec
        self.renderer = Renderer(spec, scene)
        self.targets = [(str(h), int(p)) for h, p in targets]
        self.sysids = [int(s) for s in sysids]
        self.rng = rng
        self.n = len(self.sysids)
        self.sending = np.ones(self.n, dtype=bool)
        self.frames_sent = np.zeros(self.n, dtype=int)
        self.bytes_sent = np.zeros(self.n, dtype=int)
        self.send_errors = np.zeros(self.n, dtype=int)
        self.frame_id = 0  # of the next frame (one count for all vehicles: gaps show losses)
        self._next = 0  # index of the next frame due
        self._t0: float | None = None
        self._socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in self.sysids]

    def close(self) -> None:
        """Close the transmitters' sockets."""
        for s in self._socks:
            s.close()

    def tick(self, t: float, pos: np.ndarray, euler: np.ndarray) -> bool:
        """Render and send every vehicle's frame if one is due by ``t`` [s]; True if sent.

        Parameters
        ----------
        t : float, [s]
            Simulated time (the vehicles' boot time).
        pos : (n, 3) ndarray, room [m]
            True positions.
        euler : (n, 3) ndarray, [rad]
            True roll, pitch (FRD) and room heading.
        """
        if self._t0 is None:
            self._t0 = float(t)
        if t + 1e-9 < self._t0 + self._next / self.spec.fps:
            return False
        while self._t0 + self._next / self.spec.fps <= t + 1e-9:
            self._next += 1
        fid = self.frame_id
        self.frame_id += 1
        on = np.flatnonzero(self.sending)
        if not len(on):
            return True
        pos, att = np.asarray(pos, float)[on], attitude_of(euler)[on]
        frames = self.renderer.render_many(t, pos, att, self.rng)
        stamp = int(t * 1000) & 0xFFFFFFFF  # as the autopilot's time_boot_ms
        for fr, i in zip(frames, on, strict=True):
            grams = video.encode_frame(fr.image, self.sysids[i], fid, stamp, self.spec.hfov_deg)
            for g in grams:
                try:
                    self._socks[i].sendto(g, self.targets[i])
                except OSError:
                    self.send_errors[i] += 1
                    continue
                self.bytes_sent[i] += len(g)
            self.frames_sent[i] += 1
        return True


__all__ = ["SimVideo", "attitude_of", "world_spheres"]
