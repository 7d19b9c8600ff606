"""Room ENU <-> vehicle local NED frames: the one conversion the ground station and the
simulated vehicles use.

The room frame is right-handed with z up (x, y horizontal). Its x-axis points at an angle
``yaw`` [rad], counter-clockwise seen from above, from true East. A vehicle's local frame is
MAVLink's LOCAL_NED: x North, y East, z Down, with its origin at ``origin_ned`` (the room's
origin expressed in the vehicle's NED frame, [m]).

Positions, room -> NED::

    e = cos(yaw) x - sin(yaw) y          (true East)
    n = sin(yaw) x + cos(yaw) y          (true North)
    p_ned = (n, e, -z) + origin_ned

Velocities and accelerations use the same rotation without the offset. Headings: a room
heading ``psi`` (counter-clockwise from the room's x-axis) is the compass heading
``pi/2 - (psi + yaw)`` in NED (clockwise from North), wrapped to [-pi, pi).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def wrap_angle(a):
    """Wrap angles to [-pi, pi).

    Parameters
    ----------
    a : float or ndarray, [rad]

    Returns
    -------
    float or ndarray, [rad]
    """
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class RoomFrame:
    """The room's placement relative to the vehicles' local NED frame.

    Parameters
    ----------
    yaw : float, [rad]
        Angle from true East to the room's x-axis, counter-clockwise seen from above.
    origin_ned : (3,) array_like, [m]
        The room origin in the vehicle's local NED frame (zero when the EKF origin is the room
        origin, as the ground station sets it).
    """

    yaw: float = 0.0
    origin_ned: tuple[float, float, float] = field(default=(0.0, 0.0, 0.0))

    def _rotation(self) -> np.ndarray:
        """(3, 3) matrix taking room ENU-style vectors to NED vectors."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        # rows: n, e, d as functions of (x, y, z)
        return np.array([[s, c, 0.0], [c, -s, 0.0], [0.0, 0.0, -1.0]])

    def vec_to_ned(self, v) -> np.ndarray:
        """Rotate room vectors (velocity, acceleration) into NED.

        Parameters
        ----------
        v : (..., 3) array_like, room frame [m/s or m/s^2]

        Returns
        -------
        (..., 3) ndarray, NED
        """
        return np.asarray(v, dtype=float) @ self._rotation().T

    def vec_to_room(self, v_ned) -> np.ndarray:
        """Rotate NED vectors into the room frame (inverse of :meth:`vec_to_ned`).

        Parameters
        ----------
        v_ned : (..., 3) array_like, NED

        Returns
        -------
        (..., 3) ndarray, room frame
        """
        # The rotation is orthogonal (and symmetric here), so its inverse is its transpose.
        return np.asarray(v_ned, dtype=float) @ self._rotation()

    def pos_to_ned(self, p) -> np.ndarray:
        """Room positions to local NED positions.

        Parameters
        ----------
        p : (..., 3) array_like, room frame [m]

        Returns
        -------
        (..., 3) ndarray, NED [m]
        """
        return self.vec_to_ned(p) + np.asarray(self.origin_ned, dtype=float)

    def pos_to_room(self, p_ned) -> np.ndarray:
        """Local NED positions to room positions.

        Parameters
        ----------
        p_ned : (..., 3) array_like, NED [m]

        Returns
        -------
        (..., 3) ndarray, room frame [m]
        """
        return self.vec_to_room(np.asarray(p_ned, dtype=float) - np.asarray(self.origin_ned))

    def yaw_to_ned(self, psi):
        """Room heading (CCW from the room x-axis) to NED yaw (clockwise from North).

        Parameters
        ----------
        psi : float or (n,) ndarray, [rad]

        Returns
        -------
        float or (n,) ndarray, [rad] in [-pi, pi)
        """
        return wrap_angle(np.pi / 2.0 - (np.asarray(psi, dtype=float) + self.yaw))

    def yaw_to_room(self, yaw_ned):
        """NED yaw to room heading (inverse of :meth:`yaw_to_ned`).

        Parameters
        ----------
        yaw_ned : float or (n,) ndarray, [rad]

        Returns
        -------
        float or (n,) ndarray, [rad] in [-pi, pi)
        """
        return wrap_angle(np.pi / 2.0 - np.asarray(yaw_ned, dtype=float) - self.yaw)


#: [m] per degree of latitude (ArduPilot's LOCATION_SCALING_FACTOR x 1e7: the WGS-84
#: equatorial radius, a sphere)
METRES_PER_DEGREE = 6378137.0 * np.pi / 180.0


def ne_offset(frm, to) -> np.ndarray:
    """North and East [m] from geodetic point ``frm`` to ``to`` (ArduPilot's
    ``Location::get_distance_NE``: a sphere, the longitude scaled at the mean latitude).

    ``n = (lat_to - lat_frm) k``, ``e = (lon_to - lon_frm) k cos((lat_frm + lat_to) / 2)``,
    ``k`` = :data:`METRES_PER_DEGREE`.

    Parameters
    ----------
    frm, to : (..., 2+) array_like, (lat, lon[, alt]) [deg, deg, m]; altitudes are not used

    Returns
    -------
    (..., 2) ndarray, [m]
    """
    a = np.asarray(frm, dtype=float)
    b = np.asarray(to, dtype=float)
    lat_mid = np.radians(0.5 * (a[..., 0] + b[..., 0]))
    n = (b[..., 0] - a[..., 0]) * METRES_PER_DEGREE
    e = (b[..., 1] - a[..., 1]) * METRES_PER_DEGREE * np.cos(lat_mid)
    return np.stack([n, e], axis=-1)


def room_frames(yaw: float, room_origin, vehicle_origins) -> list[RoomFrame]:
    """One :class:`RoomFrame` per vehicle whose EKF origin is ``vehicle_origins[i]``, for a
    room whose origin is the geodetic point ``room_origin`` (outdoors every GPS-equipped
    ArduCopter sets its own EKF origin: six local NED frames, one room).

    The room origin in vehicle ``i``'s NED frame is ``(n, e) = ne_offset(origin_i, room)``;
    its down offset is 0: heights stay each vehicle's own above its EKF origin (the
    barometer's, ArduCopter's default height source, zero where it booted), as for vehicles
    on one flat floor; the origins' GPS altitudes (metres apart on real receivers) are not
    used.

    Parameters
    ----------
    yaw : float, [rad]
    room_origin : (lat, lon, alt) [deg, deg, m]
    vehicle_origins : (n, 3) array_like, [deg, deg, m]

    Returns
    -------
    list of RoomFrame, length n
    """
    ne = ne_offset(np.asarray(vehicle_origins, dtype=float), np.asarray(room_origin, float))
    return [RoomFrame(yaw=yaw, origin_ned=(float(n), float(e), 0.0)) for n, e in ne]
