"""The parameter protocol of one simulated vehicle (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): PARAM_REQUEST_LIST, PARAM_REQUEST_READ
and PARAM_SET answered with PARAM_VALUE from its :class:`~flocking.sitl.param_store.ParamStore`,
and the boot-only parameters (ArduPilot's ``@RebootRequired``: a PARAM_SET of one is stored and
echoed, and takes effect at the next boot, :meth:`ParamService.reboot`).
"""

from __future__ import annotations

from flocking.mavlink.ardupilot import BOOT_PARAMS
from flocking.mavlink.mav import mavlink as M


class ParamService:
    """Parameters over MAVLink, and the values read at boot (``boot_params``)."""

    def _init_param_service(self) -> None:
        self.boot_params: dict[str, float] = {}
        self._read_boot_params()

    def _read_boot_params(self) -> None:
        self.boot_params = {name: self.params[name] for name in BOOT_PARAMS}

    def reboot(self) -> None:
        """Read the boot-only parameters again (what a reboot does to them; nothing else of
        a reboot is modelled). Only on the ground, disarmed."""
        with self.lock:
            if self.armed:
                raise RuntimeError(f"vehicle {self.sysid} is armed: no reboot in flight")
            self._read_boot_params()

    def _param_value(self, name: str):
        value = self.params[name]
        return M.MAVLink_param_value_message(
            name.encode(),
            value,
            self.params.type_of(name),
            len(self.params.names()),
            self.params.index(name),
        )

    def _on_param_request_list(self, msg, now):
        if not self._for_me(msg.target_system):
            return []
        return [self._param_value(n) for n in self.params.names()]

    def _on_param_request_read(self, msg, now):
        if not self._for_me(msg.target_system):
            return []
        names = self.params.names()
        if msg.param_index >= 0:
            if msg.param_index >= len(names):
                return []
            return [self._param_value(names[msg.param_index])]
        if msg.param_id in self.params.values:
            return [self._param_value(msg.param_id)]
        return []

    def _on_param_set(self, msg, now):
        if not self._for_me(msg.target_system):
            return []
        if not self.params.set(msg.param_id, float(msg.param_value)):
            return []
        return [self._param_value(msg.param_id)]
