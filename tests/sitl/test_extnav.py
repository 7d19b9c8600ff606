"""External navigation (EK3_SRC1_POSXY = 6): indoors a vehicle has a position only while it
receives VISION_POSITION_ESTIMATE, flies on that estimate, and lands when it stops."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import M, free_udp_port, settled_at

RATE = 20.0  # [Hz] simulated, the external fixes
EXTNAV = {"EK3_SRC1_POSXY": 6, "EK3_SRC1_POSZ": 6, "VISO_TYPE": 1}


def extnav_streamer(st, fleet, bias_ned=(0.0, 0.0, 0.0)):
    """Send vehicle 1 its true position (+ bias) as VISION_POSITION_ESTIMATE at RATE."""
    state = {"on": True}

    def send():
        if not state["on"] or 1 not in st.route:
            return False
        q = fleet.room.pos_to_ned(fleet.snapshot().q[0]) + np.asarray(bias_ned)
        st.mav(1).vision_position_estimate_send(int(fleet.now() * 1e6), *q, 0.0, 0.0, 0.0)
        return True

    st.stream(send, 1.0 / RATE)  # mission time, in the station's I/O loop
    return state


@pytest.fixture
def indoor(fleets, station_factory):
    port = free_udp_port()
    st = station_factory(f"udpin:127.0.0.1:{port}")
    fleet = fleets(f"udpout:127.0.0.1:{port}", plant=PointMassPlant(), count=1, params=EXTNAV)
    st.wait_vehicles([1])
    st.set_origin(1)
    return st, fleet


def fly(st):
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert st.command(1, M.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 2.0) == M.MAV_RESULT_ACCEPTED


def test_no_guided_without_external_fixes_then_flight_on_them(indoor):
    st, fleet = indoor
    assert st.set_mode(1, "GUIDED") == M.MAV_RESULT_FAILED  # origin alone is not enough
    extnav_streamer(st, fleet)
    st.pump(0.3)
    fly(st)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -2.0), 0.05), "takeoff on external fixes")
    assert st.set_mode(1, "LAND") == 0
    st.pump(15, lambda: not st.armed(1), "landed")


def test_a_biased_fix_moves_the_real_vehicle(indoor):
    st, fleet = indoor
    extnav_streamer(st, fleet, bias_ned=(0.5, 0.0, 0.0))  # the fixes say 0.5 m further North
    st.pump(0.3)
    fly(st)
    st.pump(15, lambda: settled_at(st, 1, (0.5, 0.0, -2.0), 0.05), "hover (estimate)")
    st.position_target(1, (2.0, 0.0, -2.0))
    st.pump(15, lambda: settled_at(st, 1, (2.0, 0.0, -2.0), 0.05), "target (estimate)")
    # in truth it stands 0.5 m short: room y (North) 1.5
    np.testing.assert_allclose(fleet.snapshot().q[0], [0.0, 1.5, 2.0], atol=0.06)
    assert st.set_mode(1, "LAND") == 0
    st.pump(15, lambda: not st.armed(1), "landed")


def test_losing_the_fixes_in_flight_lands(indoor):
    st, fleet = indoor
    stream = extnav_streamer(st, fleet)
    st.pump(0.3)
    fly(st)
    st.pump(15, lambda: settled_at(st, 1, (0, 0, -2.0), 0.05), "takeoff")
    stream["on"] = False
    st.pump(5, lambda: st.mode(1) == "LAND", "EKF failsafe LAND")
    st.pump(20, lambda: not st.armed(1), "landed and disarmed")
    assert fleet.snapshot().q[0, 2] == 0.0
    ap = fleet.autopilots[0]
    when = [t for t, text in ap.events if "EKF Failsafe" in text]
    assert len(when) == 1  # EKF_FAILSAFE_TIME after the last fix it received
    assert 1.0 < when[0] - ap.extnav_t <= 1.0 + 2 * fleet.dt
