"""Built-in layouts and the TOML layout file format."""

import numpy as np
import pytest

from flocking.localization import (
    BUILTIN_LAYOUTS,
    LayoutError,
    builtin_layout,
    check_anchors,
    layout_to_toml,
    paper_room_layout,
)
from flocking.localization.io import read_layout, resolve_layout


def test_paper_room():
    lay = paper_room_layout()
    a = lay.anchors
    assert a.shape == (23, 3) and lay.dim == 3
    assert (lay.room_min, lay.room_max) == ((0.0, 0.0, 0.0), (10.0, 8.0, 3.0))
    assert len(set(lay.ids.tolist())) == 23
    assert np.sum(a[:, 2] == 3.0) == 9  # ceiling
    floor = a[a[:, 2] == 0.0]
    assert {tuple(p[:2]) for p in floor} == {(0, 0), (10, 0), (10, 8), (0, 8)}
    on_wall = (a[:, 0] % 10 == 0) | (a[:, 1] % 8 == 0)
    assert np.sum(on_wall & (a[:, 2] > 0) & (a[:, 2] < 3)) == 10
    check_anchors(a)
    np.testing.assert_allclose(lay.sigmas, 0.1)


def test_box_and_floor():
    box = builtin_layout("box")
    assert {tuple(p) for p in box.anchors} == {
        (x, y, z) for x in (0, 10) for y in (0, 8) for z in (0, 3)
    }
    floor = builtin_layout("floor-2d")
    assert floor.dim == 2 and floor.anchors.shape == (8, 2)
    assert set(BUILTIN_LAYOUTS) == {"paper-room", "box", "floor-2d"}


def test_with_sigma():
    lay = paper_room_layout().with_sigma(0.25)
    np.testing.assert_allclose(lay.sigmas, 0.25)
    with pytest.raises(LayoutError):
        lay.with_sigma(-1.0)


def test_toml_round_trip(tmp_path):
    for name in BUILTIN_LAYOUTS:
        lay = builtin_layout(name)
        p = tmp_path / f"{name}.toml"
        p.write_text(layout_to_toml(lay))
        back = read_layout(p)
        assert back == lay
        assert resolve_layout(str(p)) == lay


def test_toml_user_file_with_defaults(tmp_path):
    p = tmp_path / "lab.toml"
    p.write_text(
        "sigma = 0.2\n"
        "[[node]]\nid = 1\nposition = [0, 0, 2.5]\n"
        "[[node]]\nid = 2\nposition = [6, 0, 2.5]\nsigma = 0.05\n"
        "[[node]]\nid = 3\nposition = [6, 5, 0]\n"
        "[[node]]\nid = 4\nposition = [0, 5, 1]\n"
    )
    lay = read_layout(p)
    assert lay.name == "lab"
    np.testing.assert_allclose(lay.sigmas, [0.2, 0.05, 0.2, 0.2])
    assert lay.room_min == (0.0, 0.0, 0.0) and lay.room_max == (6.0, 5.0, 2.5)


NODES4 = (
    "[[node]]\nid = 1\nposition = [0, 0, 0]\n"
    "[[node]]\nid = 2\nposition = [4, 0, 0]\n"
    "[[node]]\nid = 3\nposition = [0, 4, 0]\n"
    "[[node]]\nid = 4\nposition = [0, 0, 3]\n"
)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("name = ", "invalid TOML"),
        ("name = 'x'\n", r"no \[\[node\]\] entries"),
        ("colour = 1\n" + NODES4, "unknown key 'colour'"),
        (NODES4 + "[[node]]\nid = 5\nposition = [1, 1, 1]\nsgima = 1\n", "unknown key 'sgima'"),
        (NODES4 + "[[node]]\nposition = [1, 1, 1]\n", "has no id"),
        (NODES4 + "[[node]]\nid = 'a'\nposition = [1, 1, 1]\n", "id must be an integer"),
        (NODES4 + "[[node]]\nid = 3\nposition = [1, 1, 1]\n", "duplicate node id 3"),
        (NODES4 + "[[node]]\nid = 5\nposition = [1, 1]\n", "node 5 position has 2 numbers"),
        (NODES4 + "[[node]]\nid = 5\nposition = [1, 1, 1, 1]\n", "2 or 3 numbers"),
        (NODES4 + "[[node]]\nid = 5\nposition = ['a', 1, 1]\n", "list of numbers"),
        (NODES4 + "[[node]]\nid = 5\nposition = [1, 1, 1]\nsigma = -0.1\n", "sigma must be > 0"),
        (NODES4 + "[[node]]\nid = 5\nposition = [0, 0, 3]\n", "nodes 4 and 5 coincide"),
        (NODES4.replace("[0, 0, 3]", "[3, 3, 0]"), "coplanar"),
        (NODES4 + "[room]\nmin = [0, 0, 0]\nmax = [2, 2, 2]\n", "outside the room"),
        (NODES4 + "[room]\nmin = [0, 0]\nmax = [5, 5]\n", "room min/max must have 3"),
        (NODES4 + "[room]\nmin = [0, 0, 0]\n", "needs both min and max"),
        ("[[node]]\nid = 1\nposition = [0, 0, 0]\n", "at least 4"),
    ],
)
def test_toml_errors_are_one_clear_line(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(LayoutError, match=match) as info:
        read_layout(p)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(p))


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(LayoutError, match="no such layout file"):
        read_layout(tmp_path / "nope.toml")
    with pytest.raises(LayoutError, match="built-in layouts: paper-room, box, floor-2d"):
        resolve_layout("paper_room")
