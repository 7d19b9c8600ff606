"""One vehicle behind the station's own Link and VehicleHandle, either kind: a real
ArduCopter SITL instance or a ``flocking sitl`` vehicle (:class:`~flocking.sitl.sim_vehicle.
SimFleet`), at the same speed-up, for the behavioural suite that holds the second to the
first. The rig keeps the vehicle's messages with its own clock (``time_boot_ms``)."""

from __future__ import annotations

import time

from arducopter_sitl import HOME, SPEEDUP, ArduCopterFleet, free_udp_port

from flocking.gcs.link import Link, StationLinks
from flocking.mavlink.mav import mavlink

M = mavlink
KINDS = ("flocking-sitl", "arducopter")


class VehicleRig:
    """``kind`` in :data:`KINDS`; ``handle`` is the station's VehicleHandle of system 1."""

    def __init__(self, kind: str, speedup: float = SPEEDUP, instance=None):
        self.kind, self.speedup = kind, float(speedup)
        self.sitl = self.copter = None
        self.sysid = 1
        self.home = HOME  # its EKF origin (GPS) [deg, deg, m]
        self.ground_z = 0.0  # [m] its reported height on the ground before the last takeoff
        if kind == "arducopter":
            if instance is None:  # one of its own, else one of a running fleet's (not ours)
                self.copter = ArduCopterFleet(1, speedup=speedup).start()
                self.copter.wait_ready()
                instance = self.copter.instances[0]
            url, self.sysid, self.home = instance.url, instance.sysid, instance.home
        else:
            from flocking.sitl.sim_vehicle import SimFleet

            port = free_udp_port()
            url = f"udpin:127.0.0.1:{port}"
            # outdoors, as the ArduCopter instance: an EKF origin of its own (GPS)
            self.sitl = SimFleet(
                f"udpout:127.0.0.1:{port}", count=1, time_scale=speedup, origin=HOME
            ).start()
        self.link = Link(url, heartbeat_period=1.0 / speedup)
        self.station = StationLinks([self.link]).start()
        self.handle = self.station.wait_for([self.sysid], 30.0)[self.sysid]
        self.handle.timeout, self.handle.retries = 1.0, 3
        self.history: list = []  # (vehicle time [s], message) of every LOCAL_POSITION_NED
        self.states: list = []  # (vehicle time [s], mode, armed) at every heartbeat
        # recorded in the link's I/O thread as each message is delivered: a watcher that polls
        # ``latest`` misses messages, and dates them late, when the machine is loaded
        deliver = self.handle.deliver

        def recording(msg) -> None:
            deliver(msg)
            if msg.get_srcComponent() != self.handle.compid:
                return
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.history.append((msg.time_boot_ms * 1e-3, msg))
            elif kind == "HEARTBEAT":
                self.states.append((self.now(), self.handle.mode, self.handle.armed))

        self.handle.deliver = recording
        if self.handle.param("FS_GCS_ENABLE") != 0:  # ArduCopter's default (a shared one)
            self.handle.set_param("FS_GCS_ENABLE", 0)
        for mid, hz in ((M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10.0),
                        (M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 10.0)):  # fmt: skip
            self.handle.set_message_interval(mid, hz * speedup)

    # ------------------------------------------------------------------ clocks
    def now(self) -> float:
        """The vehicle's clock [s]: its newest LOCAL_POSITION_NED's time_boot_ms."""
        lp = self.handle.latest.get("LOCAL_POSITION_NED")
        return 0.0 if lp is None else lp.time_boot_ms * 1e-3

    def wait(self, predicate, seconds: float) -> bool:
        """Until ``predicate(rig)`` holds, for ``seconds`` of the vehicle's clock (which runs
        slower than the speed-up on a loaded machine; a wall-clock guard of 5 times the
        speed-up's time + 5 s in case the vehicle stops reporting)."""
        end = self.now() + seconds
        guard = time.monotonic() + 5.0 * seconds / self.speedup + 5.0
        while self.now() < end and time.monotonic() < guard:
            if predicate(self):
                return True
            time.sleep(0.01)
        return bool(predicate(self))

    # ------------------------------------------------------------------ state
    @property
    def z(self) -> float:
        """Height [m] above the EKF origin (up)."""
        return -self.handle.latest["LOCAL_POSITION_NED"].z

    def position(self):
        lp = self.handle.latest["LOCAL_POSITION_NED"]
        return (lp.x, lp.y, lp.z), (lp.vx, lp.vy, lp.vz)

    def target(self, mask: int, p=(0, 0, 0), v=(0, 0, 0), a=(0, 0, 0)) -> None:
        self.handle.send(
            M.MAVLink_set_position_target_local_ned_message(
                0, self.sysid, 1, M.MAV_FRAME_LOCAL_NED, mask, *map(float, p), *map(float, v),
                *map(float, a), 0.0, 0.0,
            )
        )  # fmt: skip

    def stream(self, seconds: float, mask: int, hz: float = 10.0, **fields) -> None:
        """SET_POSITION_TARGET_LOCAL_NED at ``hz`` for ``seconds`` of the vehicle's clock."""
        end = self.now() + seconds
        while self.now() < end:
            self.target(mask, **fields)
            time.sleep(1.0 / (hz * self.speedup))

    def take_off(self, altitude: float = 1.5) -> None:
        h = self.handle
        self.ground_z = self.z
        h.set_mode("GUIDED")
        h.arm()
        h.takeoff(altitude)
        assert self.wait(lambda r: abs(r.z - altitude) < 0.05 and h.in_air, 20.0), self.z

    def land_and_disarm(self) -> None:
        h = self.handle
        if h.armed:
            h.land()
        assert self.wait(lambda r: not r.handle.armed, 40.0), "not disarmed after LAND"

    def close(self) -> None:
        self.station.stop()
        if self.sitl is not None:
            self.sitl.stop()
        if self.copter is not None:
            self.copter.stop()
