"""Random bytes and random TOML values in every scenario key: a one-line refusal or a scenario.

In process (fast, many examples) for the loading and validation layers every command goes
through; a few of the same inputs through the real command line are in
``test_hostile_inputs.py`` and, property-based, below (marked slow).
"""

from __future__ import annotations

import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cli_helpers import TINY
from flocking.experiments.sweep_spec import load_sweep_spec
from flocking.scenarios import ScenarioError, dumps, load_scenario
from flocking.scenarios.resolve import Override, resolve_raw
from flocking.scenarios.toml_io import read_toml
from hostile_helpers import WarmCLI, assert_refused

BASE = tomllib.loads(TINY)
RESOLVED = load_scenario("paper").to_dict()


def _keys(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _keys(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


KEYS = sorted(set(_keys(RESOLVED)) | {"agents.colour", "params.nope", "stop", "obstacles"})

scalars = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from([0, 1, -1, 10**12, 2**63 - 1, -(2**63)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e308, -1e308, 1e-9]),
    st.booleans(),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)


def _set(d, key, value):
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        nxt = node.get(p)
        node[p] = dict(nxt) if isinstance(nxt, dict) else {}
        node = node[p]
    node[parts[-1]] = value
    return out


def _one_line(msg: str, source: str) -> None:
    assert "\n" not in msg
    assert msg.startswith(f"{source}: "), msg


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(KEYS), value=values)
def test_a_random_value_in_any_key_is_a_scenario_or_one_line(key, value):
    try:
        scen = resolve_raw(_set(BASE, key, value), "f.toml", [], check=True)
    except ScenarioError as exc:
        _one_line(str(exc), "f.toml")
        return
    # what is accepted is written as a scenario.toml that reads back as the same scenario
    assert resolve_raw(tomllib.loads(dumps(scen.to_dict())), "g.toml", []) == scen


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(KEYS), value=values)
def test_a_random_override_is_blamed_on_the_override(key, value):
    source = f"--set {key}=..."
    try:
        resolve_raw(BASE, "f.toml", [Override(key, value, source)], check=True)
    except ScenarioError as exc:
        _one_line(str(exc), source)  # the file is fine: only the override can be wrong


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=300))
def test_random_bytes_as_a_scenario_or_sweep_file(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("bytes") / "x.toml"
    path.write_bytes(data)
    for load in (read_toml, load_sweep_spec, lambda p: load_scenario(str(p))):
        try:
            load(path)
        except ScenarioError as exc:
            _one_line(str(exc), str(path))


def test_an_accepted_random_scenario_round_trips():
    scen = resolve_raw(_set(BASE, "params.c1_alpha", 3.0), "f.toml", [])
    again = resolve_raw(tomllib.loads(dumps(scen.to_dict())), "g.toml", [])
    assert again == scen
    assert math.isclose(again.params["c2_alpha"], 2 * math.sqrt(3.0))


@pytest.fixture(scope="module")
def warm(tmp_path_factory):
    runner = WarmCLI(tmp_path_factory.mktemp("warm-io"))
    yield runner
    runner.close()


QUIET_HEALTH = [HealthCheck.function_scoped_fixture, HealthCheck.too_slow]


@settings(max_examples=30, deadline=None, suppress_health_check=QUIET_HEALTH)
@given(key=st.sampled_from(KEYS), value=values)
def test_random_values_through_the_command_line(warm, tmp_path_factory, key, value):
    """The same property through `flocking scenarios FILE` and `run --set` in processes."""
    folder = tmp_path_factory.mktemp("values")
    try:
        text = dumps(_set(BASE, key, value))
    except (TypeError, ValueError):
        text = None  # not writable as TOML (NaN, None in a list): no file can hold it
    if text is not None:
        (folder / "r.toml").write_text(text)
        res = warm("scenarios", "r.toml", cwd=folder)
        if res.returncode != 0:
            assert_refused(res, "r.toml")
        else:
            assert tomllib.loads(res.stdout)  # the resolved scenario, as TOML
    (folder / "t.toml").write_text(TINY)
    item = f"{key}={value!r}"
    res = warm("run", "t.toml", "--set", item, "--set", "simulation.duration=0.0001",
               "--out", "o", cwd=folder)  # fmt: skip
    assert_refused(res)  # the duration alone makes every run refusable before it starts
    assert not (folder / "o").exists()


@settings(max_examples=300, deadline=None)
@given(item=st.text(max_size=30))
def test_any_set_string_is_an_override_or_a_refusal_naming_it(item):
    from flocking.scenarios.resolve import parse_set

    try:
        override = parse_set(item)
        resolve_raw(BASE, "f.toml", [override], check=True)
    except ScenarioError as exc:
        assert "\n" not in str(exc).strip("\n") or "\n" in item  # only the user's own text
        assert str(exc).startswith(f"--set {item}"), str(exc)


#: Issue 19's bad cameras, each through `flocking formation --set` (the camera is off in
#: formation-obstacle, so each refusal is the value's own).
BAD_CAMERAS = [
    ("perception.width=0", "perception.width"),
    ("perception.height=-120", "perception.height"),
    ("perception.hfov_deg=180", "perception.hfov_deg"),
    ("perception.hfov_deg=270.5", "perception.hfov_deg"),
    ("perception.fps=0", "perception.fps"),
    ("perception.fps=-30", "perception.fps"),
    ("perception.noise_sigma=-0.1", "perception.noise_sigma"),
    ("perception.camera=maybe", "perception.camera"),
]

#: The room a formation flies in (`[room] layout`): an unknown room, a table that is not one,
#: a start through the room's ceiling, a slot nearer its ceiling than the law can hold a vehicle.
BAD_ROOMS = [
    (["room.layout=attic"], "room.layout"),
    (["room.layout=3"], "room.layout"),
    (["room=paper-room"], "room"),
    (["room.layout=paper-room", "vehicles.region=[[0.5, 1.0, 1.4], [1.0, 7.0, 2.8]]"],
     "vehicles.region"),
    (["room.layout=paper-room", "formation.H0=2.6"], "room.layout"),
]  # fmt: skip


@pytest.mark.parametrize(("items", "key"), BAD_ROOMS)
def test_a_bad_room_is_refused_before_the_formation_flies(warm, tmp_path, items, key):
    sets = [a for item in items for a in ("--set", item)]
    res = warm("formation", "formation-camera", *sets, "--out", "o", cwd=tmp_path)
    assert_refused(res, key)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("item", "key"), BAD_CAMERAS)
def test_a_bad_camera_is_refused_before_the_formation_flies(warm, tmp_path, item, key):
    res = warm("formation", "formation-obstacle", "--set", item, "--out", "o", cwd=tmp_path)
    assert_refused(res, key)
    assert not (tmp_path / "o").exists()


def test_a_camera_without_the_vision_extra_is_refused_naming_the_extra(tmp_path):
    """OpenCV hidden from the interpreter (``sys.modules["cv2"] = None``): the import system's
    own way of saying a module is not installed."""
    import subprocess
    import sys

    from hostile_helpers import env

    code = ("import sys; sys.modules['cv2'] = None; from flocking.cli import main; "
            "sys.exit(main(sys.argv[1:]))")  # fmt: skip
    for args in (["formation-camera"], ["formation-obstacle", "--set", "perception.camera=on"]):
        res = subprocess.run([sys.executable, "-c", code, "formation", *args, "--out", "o"],
                             capture_output=True, text=True, cwd=tmp_path, env=env(),
                             timeout=120)  # fmt: skip
        line = assert_refused(res, "perception.camera", "vision")
        assert "flocking[vision]" in line
        assert not (tmp_path / "o").exists()
