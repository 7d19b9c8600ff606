"""The generated reference has no holes: a scenario, formation or mission-file key added to a
schema dataclass without an entry in its numpydoc ``Attributes``, or a ``metrics.json`` key
without its unit in ``docs/_ext/metrics.toml``, fails here (and fails the docs build)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "docs" / "_ext"))
import flocking_reference as ref  # noqa: E402


def test_every_schema_key_is_documented():
    assert ref.undocumented() == []


def test_a_key_without_documentation_is_caught(monkeypatch):
    """The check can fail: a field added to a schema dataclass without an Attributes entry."""
    from flocking.scenarios import schema

    @dataclass(frozen=True)
    class WithNewKey(schema.SimulationSpec):
        """The ``[simulation]`` table with one key more."""

        brand_new_key: float = 1.0

    formats = ref._formats

    def patched():
        out = formats()
        title, tables = out["scenario"]
        tables = [
            ref.Table(t.path, WithNewKey) if t.cls is schema.SimulationSpec else t for t in tables
        ]
        out["scenario"] = (title, tables)
        return out

    monkeypatch.setattr(ref, "_formats", patched)
    assert ref.undocumented() == ["scenario: WithNewKey.brand_new_key (simulation.brand_new_key)"]


@pytest.fixture(scope="module")
def written_metrics():
    return ref.run_metrics()


def test_every_metric_is_documented(written_metrics):
    assert ref.metric_gaps(written_metrics) == []


def test_a_metric_without_documentation_is_caught(written_metrics):
    keys = {k: set(v) for k, v in written_metrics.items()}
    keys["run"].add("brand_new_metric")
    assert ref.metric_gaps(keys) == ["run: brand_new_metric is written but not documented"]


def test_allowed_values_come_from_the_validator():
    page = ref.keys_page("scenario")
    row = next(line for line in page.splitlines() if line.startswith("| `simulation.dt`"))
    assert "must be > 0" in row
    row = next(line for line in page.splitlines() if line.startswith("| `agents.distribution`"))
    assert "uniform, grid" in row
