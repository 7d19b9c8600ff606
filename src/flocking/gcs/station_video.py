"""The station's steps for a mission with cameras (``[perception] camera = "on"``), called
by :mod:`flocking.gcs.station`: bind the video ports before anything else opens, match them
with the vehicles once they are found, wait for every vehicle's first frame in preflight,
fly the :class:`~flocking.gcs.video_fleet.VideoFleet`, and add the video figures to the
run's metrics.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from flocking.base.clock import Clock
from flocking.gcs.preflight import PreflightError
from flocking.gcs.video_fleet import VideoFleet
from flocking.gcs.video_link import VideoLinks


def open_video(mission, clock: Clock) -> VideoLinks | None:
    """Every vehicle's video port bound and listening (None with the camera off).

    Raises
    ------
    UsageError
        A port that cannot be bound (in use), naming ``vehicle[k].video``.
    """
    if mission.scenario.perception.camera != "on":
        return None
    return VideoLinks.open(mission, clock).start()


def attach_video(video: VideoLinks, mission, handles, rooms, clock: Clock) -> None:
    """Match the frames with the vehicles' telemetry; refuse a vehicle none of whose frames
    came and matched within ``station.discover_timeout`` (wall, as mission time).

    Raises
    ------
    PreflightError
    """
    video.attach(handles, rooms)
    missing = video.wait_first_frames(clock.from_wall(mission.station.discover_timeout))
    if missing:
        where = ", ".join(r.text for r in video.receivers if r.sysid in missing)
        raise PreflightError(
            f"no video from vehicles {missing} on {where} within station.discover_timeout = "
            f"{mission.station.discover_timeout:g} s (is flocking sitl --camera sending there, "
            "with the mission's camera size and field of view?)"
        )


def video_fleet(fleet, video: VideoLinks | None, mission):
    """The fleet the mission flies: ``fleet`` itself without cameras."""
    if video is None:
        return fleet
    return VideoFleet(fleet, video, mission.station.video_timeout)


def add_video_metrics(result, station_metrics: dict[str, Any], flown, video, log, plan):
    """The video links' counts and byte rates (``station.video``), the stalls
    (``station.video_stalls``) and the perception figures of the simulator's closed loop
    (judged on the mission's ``[obstacles]``) added to ``result``; the result with the
    perceived spheres for the figure (``result`` itself without cameras)."""
    if video is None:
        return result
    from flocking.perception.loop_metrics import perception_metrics

    fleet = flown.fleet if isinstance(flown, VideoFleet) else flown
    t0, t1 = fleet.clock_time_of(log.t_start), fleet.clock_time_of(log.t[-1])
    station_metrics["video"] = video.metrics(t0, t1)
    station_metrics["video_timeout"] = getattr(flown, "timeout", None)
    station_metrics["video_stalls"] = list(getattr(flown, "stalls", []))
    plog = video.perception_log(fleet.clock_time_of(0.0))
    result.metrics.update(perception_metrics(plog, plan.obstacles, log.t_start))
    result.metrics["perception_camera"] = "on"
    return replace(result, perception=plog)


__all__ = ["add_video_metrics", "attach_video", "video_fleet", "open_video"]
