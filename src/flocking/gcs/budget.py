"""Radio budget: bytes per second a fleet's configured message rates need on the link,
from the packed MAVLink 2 size of each message (header 10 + payload + CRC 2, +13 signed)."""

from __future__ import annotations

from dataclasses import dataclass

from flocking.mavlink import ardupilot, mav
from flocking.mavlink.mav import mavlink

SIGNATURE_BYTES = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN

#: what the ground station sends each vehicle [Hz]
UPLINK_DEFAULT = {"SET_POSITION_TARGET_LOCAL_NED": 10.0}
#: what each vehicle sends [Hz]: the simulated vehicles' default rates (a real ArduCopter's
#: depend on its SRn_ parameters and on the station's SET_MESSAGE_INTERVAL requests)
DOWNLINK_DEFAULT = {
    mavlink.mavlink_map[mid].msgname: hz for mid, hz in ardupilot.DEFAULT_RATES.items()
}


def _message_class(name: str):
    for cls in mavlink.mavlink_map.values():
        if cls.msgname == name:
            return cls
    raise KeyError(f"no MAVLink message {name}")


def packed_size(name: str, signed: bool = False) -> int:
    """Bytes of message ``name`` on the wire at its full length (MAVLink 2 trims trailing
    zero bytes of the payload, so the size is taken with every field non-zero).

    Parameters
    ----------
    name : str
        MAVLink message name, e.g. ``"HEARTBEAT"``.
    signed : bool
        Add the 13-byte signature block.
    """
    cls = _message_class(name)
    args = []
    for ftype, length in zip(cls.fieldtypes, cls.array_lengths, strict=True):
        if ftype == "char":
            args.append(b"x" * max(length, 1))
        elif length:
            args.append([1] * length)
        else:
            args.append(1)
    codec = mav.new_codec(1, 1)
    size = len(cls(*args).pack(codec))
    return size + (SIGNATURE_BYTES if signed else 0)


@dataclass(frozen=True)
class RadioBudget:
    """Bytes per second on one radio link shared by ``vehicles`` vehicles.

    Attributes
    ----------
    uplink : float, [B/s]  station -> vehicles
    downlink : float, [B/s]  vehicles -> station
    per_message : dict name -> [B/s]
    """

    vehicles: int
    uplink: float
    downlink: float
    per_message: dict

    @property
    def total(self) -> float:
        """[B/s] both directions (a half-duplex telemetry radio carries their sum)."""
        return self.uplink + self.downlink

    @property
    def bits_per_second(self) -> float:
        """[bit/s] both directions: ``8 total``."""
        return 8.0 * self.total

    def fits(self, link_bytes_per_s: float, headroom: float = 0.5) -> bool:
        """True when the budget uses at most ``headroom`` of the link's rate."""
        return self.total <= headroom * link_bytes_per_s


def radio_budget(
    vehicles: int,
    uplink: dict | None = None,
    downlink: dict | None = None,
    station_heartbeat: float = 1.0,
    signed: bool = False,
    shared: bool = True,
    sizes: dict | None = None,
) -> RadioBudget:
    """The budget for ``vehicles`` vehicles at the given per-vehicle rates [Hz].

    Parameters
    ----------
    vehicles : int
    uplink, downlink : dict name -> Hz, per vehicle
    station_heartbeat : float, [Hz]
        The station's heartbeat: heard by all on a shared link, one per vehicle otherwise.
    signed : bool
    shared : bool
        One radio for all vehicles (True) or the budget of one vehicle's own link (False).
    sizes : dict name -> bytes, optional
        Sizes on the wire (signature included) of messages shorter than their full length.
    """
    uplink = UPLINK_DEFAULT if uplink is None else uplink
    downlink = DOWNLINK_DEFAULT if downlink is None else downlink
    n = vehicles if shared else 1
    sizes = sizes or {}

    def size(name: str) -> int:
        return sizes[name] if name in sizes else packed_size(name, signed)

    per: dict[str, float] = {}
    up = 0.0
    for name, hz in uplink.items():
        b = n * hz * size(name)
        per[name] = per.get(name, 0.0) + b
        up += b
    hb = station_heartbeat * packed_size("HEARTBEAT", signed)
    per["HEARTBEAT (station)"] = hb
    up += hb
    down = 0.0
    for name, hz in downlink.items():
        b = n * hz * size(name)
        per[name] = per.get(name, 0.0) + b
        down += b
    return RadioBudget(vehicles, up, down, per)
