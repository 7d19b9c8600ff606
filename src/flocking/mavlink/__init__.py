"""The MAVLink wire, shared by the station (:mod:`flocking.gcs`) and the simulated vehicles
(:mod:`flocking.sitl`): the pymavlink connection and its I/O thread, room/vehicle frames,
signing, parameter encodings, the .tlog, the WSN range message, and the ArduCopter facts both
sides rely on.

pymavlink (the ``mavlink`` extra) is imported only inside the vehicle side, through
:mod:`flocking.mavlink.mav`, which selects MAVLink 2 before the first import."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "MavEndpoint": "flocking.mavlink.endpoint",
    "RoomFrame": "flocking.mavlink.frames",
    "TlogWriter": "flocking.mavlink.tlog",
    "FrameAssembler": "flocking.mavlink.video",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
