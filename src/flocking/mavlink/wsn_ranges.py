"""WSN ranges over MAVLink: the convention between a range source and the ground station, and
the simulated vehicles' side of it.

In the paper (Sec. 5.2) the unknown node on a vehicle broadcasts a packet, the room's
reference nodes each measure its time of flight, and the remote PC computes the position.
The reference nodes' ranges reach the PC outside the vehicles' telemetry radio on real
hardware. For the simulated vehicles (``flocking sitl --wsn LAYOUT``) each vehicle relays the
ranges of its broadcast on its own MAVLink link, one message per broadcast:

``DEBUG_FLOAT_ARRAY`` (id 350, common.xml) with ``name = "WSN"``, ``array_id`` = the number
``m`` of reference nodes, ``data[k]`` = the range [m] measured by node ``k`` (the index in the
layout's node order, not its id), NaN for a packet node ``k`` did not receive, and
``time_usec`` = the vehicle's boot time of the broadcast [us].

One message carries all ranges of one broadcast with one time stamp (as the paper's packet
has one ``T_s``), in float32 (DISTANCE_SENSOR, one message per node, would carry centimetres
and 23 times the messages); MAVLink 2 trims the unused trailing zeros, so 23 ranges take
124 bytes on the wire (:func:`message_size`). Up to 58 nodes fit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.localization import Layout, RangingModel, simulate_ranges
from flocking.mavlink.frames import RoomFrame
from flocking.mavlink.mav import mavlink, new_codec

FloatArray = NDArray[np.float64]
M = mavlink
NAME = "WSN"
MAX_NODES = 58  # DEBUG_FLOAT_ARRAY.data


def ranges_message(now: float, ranges: FloatArray):
    """The DEBUG_FLOAT_ARRAY of one broadcast.

    Parameters
    ----------
    now : float, [s]
        The vehicle's boot time of the broadcast.
    ranges : (m,) ndarray, [m]
        Per reference node, NaN where not received; m <= 58.
    """
    r = np.asarray(ranges, dtype=float)
    if r.ndim != 1 or len(r) > MAX_NODES:
        raise ValueError(f"{len(r)} ranges: one message carries 1 to {MAX_NODES}")
    data = np.zeros(MAX_NODES)
    data[: len(r)] = r
    return M.MAVLink_debug_float_array_message(
        int(now * 1e6), NAME.encode(), len(r), [float(x) for x in data]
    )


def ranges_of(msg) -> FloatArray | None:
    """The ranges (m,) [m] of a WSN DEBUG_FLOAT_ARRAY, or None for any other message."""
    if msg is None or msg.get_type() != "DEBUG_FLOAT_ARRAY":
        return None
    name = msg.name.decode(errors="replace") if isinstance(msg.name, bytes) else msg.name
    if name.rstrip("\x00") != NAME or not 0 < msg.array_id <= MAX_NODES:
        return None
    return np.asarray(msg.data[: msg.array_id], dtype=float)


def message_size(nodes: int, signed: bool = False) -> int:
    """Bytes on the wire of one WSN message with ``nodes`` ranges."""
    size = len(ranges_message(1.0, np.ones(nodes)).pack(new_codec(1, 1)))
    return size + (M.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)


@dataclass(frozen=True)
class WsnConfig:
    """A simulated room WSN: its nodes, how often each vehicle broadcasts (simulated Hz, until
    a station sets another rate with SET_MESSAGE_INTERVAL), its error model and seed."""

    layout: Layout
    rate: float = 10.0
    model: RangingModel = field(default_factory=RangingModel)
    seed: int = 0

    def tag(self, room: RoomFrame, sysid: int) -> WsnTag:
        """The tag of vehicle ``sysid`` (its own random stream, from ``seed`` and ``sysid``)."""
        return WsnTag(self.layout, room, np.random.default_rng([self.seed, sysid]), self.model)


@dataclass
class WsnTag:
    """The room's reference nodes measuring one simulated vehicle: its ranges, drawn with the
    project's ranging model from the true position.

    Attributes
    ----------
    layout : Layout
        The reference nodes (room frame) and their noise ``sigma`` [m].
    room : RoomFrame
        The vehicles' local NED frame relative to the room.
    rng : numpy.random.Generator
    model : RangingModel
        Bias, clock offset, NLOS, packet loss.
    """

    layout: Layout
    room: RoomFrame
    rng: np.random.Generator
    model: RangingModel = field(default_factory=RangingModel)

    def __call__(self, p_ned) -> FloatArray:
        """Ranges (m,) [m] from the vehicle at local NED ``p_ned`` (3,) [m]."""
        q = self.room.pos_to_room(p_ned)
        lay = self.layout
        return simulate_ranges(q, lay.anchors, lay.sigmas, self.model, self.rng).ranges[0]
