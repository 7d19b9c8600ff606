"""The simulated autopilot is split by job (issue 17): each part defines its own names, none
shadows another's (the method resolution order would pick one silently), and the old import
path of the autopilot's names keeps working."""

from __future__ import annotations

import pytest

pytest.importorskip("pymavlink")

from flocking.sitl import autopilot  # noqa: E402
from flocking.sitl.autopilot import JOBS, CopterAutopilot  # noqa: E402


def own_names(cls) -> set[str]:
    return {n for n in vars(cls) if not (n.startswith("__") and n.endswith("__"))}


def clashes(classes) -> list[str]:
    """Names defined by more than one of ``classes``."""
    seen: dict[str, str] = {}
    out = []
    for cls in classes:
        for name in sorted(own_names(cls)):
            if name in seen:
                out.append(f"{name}: {seen[name]} and {cls.__name__}")
            seen[name] = cls.__name__
    return out


def test_no_two_jobs_define_the_same_name():
    assert clashes((*JOBS, CopterAutopilot)) == []


def test_the_check_can_fail():
    class Shadow:
        def _set_mode(self, mode, now):
            return 0

    assert clashes((*JOBS, Shadow)) == ["_set_mode: FlightModes and Shadow"]


def test_every_job_state_is_set_up(monkeypatch):
    """A new vehicle calls each job's ``_init_*`` once (its state exists before any message)."""
    calls: list[str] = []
    inits = [(job, n) for job in JOBS for n in vars(job) if n.startswith("_init_")]
    assert len(inits) >= 8
    for job, name in inits:
        orig = getattr(job, name)

        def counted(self, *args, orig=orig, name=name):
            calls.append(name)
            return orig(self, *args)

        monkeypatch.setattr(job, name, counted)
    ap = CopterAutopilot(3, origin=(47.0, 8.0, 400.0))
    assert sorted(calls) == sorted(n for _, n in inits)
    assert ap.boot_params == {"VISO_TYPE": 0.0} and ap.origin == (47.0, 8.0, 400.0)


def test_every_handler_has_one_owner():
    handlers = [n for n in dir(CopterAutopilot) if n.startswith("_on_")]
    owners = {n: [j.__name__ for j in JOBS if n in vars(j)] for n in handlers}
    assert all(len(o) == 1 for o in owners.values()), owners
    assert "_on_set_position_target_local_ned" in owners and "_on_param_set" in owners


def test_the_old_names_still_import_from_the_autopilot_module():
    for name in autopilot.__all__:
        assert getattr(autopilot, name) is not None
    assert autopilot.GUIDED == 4 and callable(autopilot.shape_towards)


def test_the_old_position_names_still_work_with_a_warning():
    """``p`` is velocity in the engine; here positions are ``q`` (issue 17), and the old names
    stand for the new ones until 0.3."""
    import numpy as np

    from flocking.sitl.sim_vehicle import FleetSnapshot

    ap = CopterAutopilot(1, home_ned=(1.0, 2.0, 0.0))
    for old, new in [("p", "q"), ("p_true", "q_true"), ("cmd_p", "cmd_q")]:
        with pytest.warns(DeprecationWarning, match=f"CopterAutopilot.{old} is now .{new}"):
            assert getattr(ap, old) is getattr(ap, new)
    with pytest.warns(DeprecationWarning):
        ap.extnav_p = np.ones(3)
    np.testing.assert_array_equal(ap.extnav_q, np.ones(3))
    q = np.zeros((2, 3))
    snap = FleetSnapshot(0.0, q, q, np.zeros(2, bool), np.zeros(2, bool), ("X", "X"), q + 1)
    with pytest.warns(DeprecationWarning, match="FleetSnapshot.p_nav is now .q_nav"):
        assert snap.p_nav is snap.q_nav
    with pytest.warns(DeprecationWarning):
        assert snap.p is snap.q
