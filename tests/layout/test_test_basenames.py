"""Every test module has a basename of its own: with ``pythonpath = tests`` and no packages,
two ``test_x.py`` in different folders make one of them fail to import."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]


def test_no_two_test_modules_share_a_basename():
    names = Counter(p.name for p in TESTS.rglob("test_*.py"))
    assert [n for n, k in names.items() if k > 1] == []
