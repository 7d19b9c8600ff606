"""MAVLink 2 signing on one simulated vehicle (a part of
:class:`~flocking.sitl.sim_vehicle.SimVehicle`): a key stored at start, or one a station sends
with SETUP_SIGNING while the vehicle is disarmed (an all-zero key with timestamp 0 turns
signing off); a SETUP_SIGNING in flight is counted and refused.
"""

from __future__ import annotations

import logging

from flocking.mavlink import signing

log = logging.getLogger("flocking.sitl.sim_vehicle")  # the vehicle's logger, as before the split


class SigningSetup:
    """Whether the vehicle signs (``signed``), and the SETUP_SIGNING it refused
    (``rejected_signing_setups``)."""

    def _init_signing(self, key: signing.SecretKey | None) -> None:
        self.signed = False
        self.rejected_signing_setups = 0
        if key is not None:
            self._enable_signing(key, signing.timestamp_now())

    def _enable_signing(self, key: signing.SecretKey, stamp: int) -> None:
        signing.enable(self.endpoint.conn, key, initial_timestamp=stamp)
        self.signed = True

    def _on_setup_signing(self, msg) -> None:
        if msg.target_system != self.sysid:
            return
        if self.autopilot.armed:  # a key is not changed in flight
            self.rejected_signing_setups += 1
            return
        key = bytes(msg.secret_key)
        if msg.initial_timestamp == 0 and not any(key):
            signing.disable(self.endpoint.conn)
            self.signed = False
            log.info("vehicle %d: signing disabled", self.sysid)
            return
        self._enable_signing(signing.SecretKey(key), int(msg.initial_timestamp))
        log.info("vehicle %d: signing enabled", self.sysid)  # never the key
