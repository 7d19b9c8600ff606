"""When one simulated vehicle sends its telemetry (a part of
:class:`~flocking.sitl.autopilot.CopterAutopilot`): a rate per message, ArduPilot's defaults
until SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM change them, GET_MESSAGE_INTERVAL and
REQUEST_MESSAGE, and the messages due at each call of :meth:`MessageRates.telemetry` (in
simulated time).
"""

from __future__ import annotations

from flocking.mavlink.ardupilot import DEFAULT_RATES, STREAMS
from flocking.mavlink.mav import mavlink as M


class MessageRates:
    """Message intervals and data streams; the telemetry due now."""

    def _init_message_rates(self) -> None:
        self.rates_hz = dict(DEFAULT_RATES)
        self.next_due: dict[int, float] = {}

    def _get_interval(self, mid: int) -> int:
        hz = self.rates_hz.get(mid)
        self.pending.append(M.MAVLink_message_interval_message(mid, int(1e6 / hz) if hz else -1))
        return M.MAV_RESULT_ACCEPTED

    def _request_message(self, mid: int, now: float) -> int:
        m = self._message(mid, now)
        if m is None:
            return M.MAV_RESULT_UNSUPPORTED
        if m is False:
            return M.MAV_RESULT_FAILED
        self.pending.append(m)
        return M.MAV_RESULT_ACCEPTED

    def _set_interval(self, mid: int, interval_us: float, now: float) -> int:
        if self._message(mid, now) is None:
            return M.MAV_RESULT_UNSUPPORTED
        if interval_us < 0:
            self.rates_hz[mid] = 0.0
        elif interval_us == 0:
            self.rates_hz[mid] = DEFAULT_RATES.get(mid, 0.0)
        else:
            self.rates_hz[mid] = 1e6 / interval_us
        self.next_due.pop(mid, None)
        return M.MAV_RESULT_ACCEPTED

    def _on_request_data_stream(self, msg, now):
        if not self._for_me(msg.target_system, msg.target_component):
            return []
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        groups = (
            STREAMS.keys() if msg.req_stream_id == M.MAV_DATA_STREAM_ALL else [msg.req_stream_id]
        )
        for g in groups:
            for mid in STREAMS.get(g, []):
                self.rates_hz[mid] = rate
                self.next_due.pop(mid, None)
        return []

    def telemetry(self, now: float) -> list:
        """Messages due at ``now`` (rates per SET_MESSAGE_INTERVAL), plus queued replies."""
        with self.lock:
            self._now = now
            out = list(self.pending)
            self.pending.clear()
            for mid, hz in self.rates_hz.items():
                if hz <= 0:
                    continue
                due = self.next_due.get(mid, now)
                if now + 1e-9 >= due:
                    m = self._message(mid, now)
                    if m is not None and m is not False:
                        out.append(m)
                    period = 1.0 / hz
                    self.next_due[mid] = max(due + period, now - period)
            return out
