"""Where the ground station gets each vehicle's WSN ranges: one small seam.

:class:`RangeSource` is all the station's WSN navigation (:mod:`flocking.gcs.wsn_nav`) reads.
:class:`MavlinkRangeSource` takes the ranges the vehicles relay on their MAVLink links
(:mod:`flocking.mavlink.wsn_ranges`: what ``flocking sitl --wsn`` sends). A real WSN whose sink
node talks to the PC over its own serial port or network would be another implementation of
the same two methods (not written: no such hardware here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.gcs.vehicle_handle import VehicleHandle
from flocking.mavlink.mav import mavlink
from flocking.mavlink.wsn_ranges import ranges_of

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RangeFrame:
    """The ranges of one broadcast of one vehicle.

    Attributes
    ----------
    stamp : int, [us]
        The source's time stamp of the broadcast (for the sim vehicles: their boot time);
        a new stamp is a new broadcast.
    received : float, [s]
        The station's clock (mission time) when it got it.
    ranges : (m,) ndarray, [m]
        Per reference node (layout order); NaN where the node did not receive it.
    """

    stamp: int
    received: float
    ranges: FloatArray


class RangeSource(Protocol):
    """Each vehicle's latest ranges, vehicles numbered in the mission's order."""

    def start(self, i: int, rate: float) -> None:
        """Ask for vehicle ``i``'s ranges at ``rate`` [Hz, mission time]; raise
        :class:`~flocking.gcs.vehicle_handle.CommandRefused` or ``CommandTimeout`` if the
        source cannot."""
        ...

    def latest(self, i: int) -> RangeFrame | None:
        """Vehicle ``i``'s newest frame, or None before the first."""
        ...


class MavlinkRangeSource:
    """Ranges relayed by the vehicles as WSN DEBUG_FLOAT_ARRAY messages.

    Parameters
    ----------
    handles : list of VehicleHandle
        In the mission's vehicle order.
    """

    def __init__(self, handles: list[VehicleHandle]):
        self.handles = list(handles)

    def start(self, i: int, rate: float) -> None:
        """Ask vehicle ``i`` for its DEBUG_FLOAT_ARRAY ranges at ``rate`` [Hz]."""
        self.handles[i].set_message_interval(mavlink.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY, rate)

    def latest(self, i: int) -> RangeFrame | None:
        """Vehicle ``i``'s newest WSN ranges with their source stamp and arrival time, or None."""
        h = self.handles[i]
        msg = h.latest.get("DEBUG_FLOAT_ARRAY")
        ranges = ranges_of(msg)
        if ranges is None:
            return None
        return RangeFrame(int(msg.time_usec), h.heard_at.get("DEBUG_FLOAT_ARRAY", 0.0), ranges)
