"""Arming at takeoff: a refusal that was a moment's is tried again, a lasting one is not."""

from __future__ import annotations

import pytest
from stationtest import make_mission

from flocking.formation.fleet import FleetError
from flocking.gcs import mavlink_fleet
from flocking.gcs.station import fly_mission
from flocking.quad.vehicle_plant import PointMassPlant
from mavtest import M, free_udp_port

CLOCK_SCALE = 5.0
N = 3


def _fleet(fleets):
    port = free_udp_port()
    fleet = fleets(f"udpout:127.0.0.1:{port}", count=N, plant=PointMassPlant(), time_scale=5.0)
    return fleet, [f"udpin:127.0.0.1:{port}"] * N


def _refuse_first_arms(ap, times: int, healthy_after: bool):
    """Vehicle ``ap`` refuses its first ``times`` arms as ArduCopter does when a check fails
    ("PreArm: ..."); after the first refusal its pre-arm health bit reads passing again
    (``healthy_after``: the check failed a moment) or failing (a check that keeps failing)."""
    arm, status = ap._arm, ap._sys_status
    refused = []

    def arm_or_refuse(on, force, now):
        if on and not force and len(refused) < times:
            refused.append(now)
            ap._event(now, "PreArm: VisOdom: not healthy", M.MAV_SEVERITY_CRITICAL)
            return M.MAV_RESULT_FAILED
        return arm(on, force, now)

    def sys_status():
        msg = status()
        if refused and not healthy_after:
            msg.onboard_control_sensors_health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
        return msg

    ap._arm, ap._sys_status = arm_or_refuse, sys_status
    return refused


def test_a_vehicle_refused_a_moment_is_armed_again_and_flies(clock, fleets, tmp_path, capsys):
    fleet, urls = _fleet(fleets)
    refused = _refuse_first_arms(fleet.autopilots[1], times=1, healthy_after=True)
    run = fly_mission(make_mission(urls), tmp_path / "flight", clock=fleet.clock)
    assert len(refused) == 1
    assert run.result.log.t_reached is not None and not run.result.log.lost
    err = capsys.readouterr().err
    assert "vehicle 2 refused to arm (PreArm: VisOdom: not healthy); arming again" in err


def test_a_vehicle_whose_checks_keep_failing_is_refused_with_its_reason(clock, fleets, tmp_path):
    fleet, urls = _fleet(fleets)
    refused = _refuse_first_arms(fleet.autopilots[1], times=99, healthy_after=False)
    with pytest.raises(FleetError, match=r"vehicle 2 refused to arm: PreArm: VisOdom") as err:
        fly_mission(make_mission(urls), tmp_path / "flight", clock=fleet.clock)
    assert "\n" not in str(err.value)
    assert len(refused) == 1  # its checks did not pass again: not asked twice


def test_arming_is_tried_at_most_arm_attempts_times(clock, fleets, tmp_path):
    fleet, urls = _fleet(fleets)
    refused = _refuse_first_arms(fleet.autopilots[1], times=99, healthy_after=True)
    with pytest.raises(FleetError, match="vehicle 2 refused to arm"):
        fly_mission(make_mission(urls), tmp_path / "flight", clock=fleet.clock)
    assert len(refused) == mavlink_fleet.ARM_ATTEMPTS
