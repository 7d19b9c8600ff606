"""The ground station: ``flocking gcs MISSION`` flies the paper's formation on MAVLink
vehicles (ArduCopters, or ``flocking sitl``) through the same mission code as the simulator."""

from flocking.base.lazy import lazy_names

_WHERE = {
    "GcsMission": "flocking.gcs.mission_file",
    "load_mission": "flocking.gcs.mission_file",
    "builtin_missions": "flocking.gcs.mission_file",
    "StationRun": "flocking.gcs.station",
    "fly_mission": "flocking.gcs.station",
    "VideoLinks": "flocking.gcs.video_link",
}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_names(__name__, _WHERE, globals())
