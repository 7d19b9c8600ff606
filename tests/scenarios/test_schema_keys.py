"""Unknown keys are named in one line, whatever characters they hold."""

from __future__ import annotations

import pytest

from flocking.scenarios import ScenarioError, scenario_from_dict


@pytest.mark.parametrize("key", ["bad\nkey", "tab\tkey", "", "ünïcode key", "a.b"])
def test_an_unknown_key_is_named_with_repr_on_one_line(key):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict({"agents": {"count": 5, key: 1}}, "f.toml")
    msg = str(err.value)
    assert "\n" not in msg and "\t" not in msg
    assert f"agents.{key!r}: unknown key" in msg


def test_a_bare_unknown_key_is_named_as_it_is():
    with pytest.raises(ScenarioError, match=r"f.toml: agents.cuont: unknown key"):
        scenario_from_dict({"agents": {"cuont": 5}}, "f.toml")
