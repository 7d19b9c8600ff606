"""``[perception]``: every bad value is one line naming the key; good ones round-trip."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.perception.config import KEYS, read_perception
from flocking.scenarios import ScenarioError


@pytest.mark.parametrize(
    ("table", "key", "needle"),
    [
        ({"width": 0}, "perception.width", "> 0"),
        ({"height": -1}, "perception.height", "> 0"),
        ({"hfov_deg": 180.0}, "perception.hfov_deg", "(0, 180)"),
        ({"hfov_deg": 200}, "perception.hfov_deg", "(0, 180)"),
        ({"fps": 0.0}, "perception.fps", "> 0"),
        ({"fps": -30}, "perception.fps", "> 0"),
        ({"noise_sigma": -0.5}, "perception.noise_sigma", ">= 0"),
        ({"camera": "maybe"}, "perception.camera", "on"),
        ({"lens": 3}, "perception", "lens"),
    ],
)
def test_bad_values_are_one_line_naming_key_and_range(table, key, needle):
    with pytest.raises(ScenarioError) as exc:
        read_perception(table, "f.toml", vision=True)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"f.toml: {key}"), msg
    assert needle in msg, msg


def test_camera_on_without_the_vision_extra_names_the_extra():
    with pytest.raises(ScenarioError, match=r"perception\.camera: .*vision extra"):
        read_perception({"camera": "on"}, "f.toml", vision=False)
    assert read_perception({"camera": "off"}, "f.toml", vision=False).camera == "off"


def test_defaults_are_the_issue_camera_and_round_trip():
    t = read_perception({}, "f.toml", vision=True)
    assert (t.spec.width, t.spec.height, t.spec.hfov_deg, t.spec.fps, t.spec.noise_sigma) == (
        160, 120, 90.0, 30.0, 2.0,
    )  # fmt: skip
    again = read_perception(t.to_dict(), "f.toml", vision=True)
    assert again == t


values = st.one_of(
    st.integers(-(2**40), 2**40), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.text(max_size=6), st.lists(st.integers(), max_size=2),
)  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(key=st.sampled_from(sorted(KEYS)), value=values)
def test_a_random_value_is_a_table_or_one_line(key, value):
    try:
        t = read_perception({key: value}, "f.toml", vision=True)
    except ScenarioError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith(f"f.toml: perception.{key}"), msg
        return
    assert read_perception(t.to_dict(), "f.toml", vision=True) == t
