"""The package's one registry (:mod:`flocking.base.plugins`): one object by its name, a family by
its prefix, each provider imported on first use."""

from __future__ import annotations

import pytest

from flocking.base import plugins


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty registry, and a folder on sys.path for provider modules."""
    monkeypatch.setattr(plugins, "_PROVIDERS", {})
    monkeypatch.setattr(plugins, "_REGISTERED", {})
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _provider(folder, module: str, *names: str) -> None:
    body = "".join(f"register({n!r}, {n.upper()!r})\n" for n in names)
    (folder / f"{module}.py").write_text("from flocking.base.plugins import register\n" + body)


def test_a_name_is_imported_on_first_use(fresh):
    _provider(fresh, "plugins_probe_one", "planner")
    plugins.provide("planner", "plugins_probe_one")
    plugins.provide("planner", "elsewhere")  # the first naming stays
    assert plugins.get("planner") == "PLANNER"
    assert plugins.get("nobody") is None


def test_a_prefix_gathers_every_provider_in_registration_order(fresh):
    _provider(fresh, "plugins_probe_b", "kind:b")
    _provider(fresh, "plugins_probe_a", "kind:a")
    plugins.provide("kind:b", "plugins_probe_b")
    plugins.provide("kind:a", "plugins_probe_a")
    plugins.register("kind:c", "C")  # registered without a provider
    plugins.register("other", "X")
    assert plugins.registered("kind:") == {"kind:c": "C", "kind:b": "KIND:B", "kind:a": "KIND:A"}
    assert plugins.registered("none:") == {}
