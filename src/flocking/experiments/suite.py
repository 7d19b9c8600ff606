"""The built-in scenario suite of the comparison, and the smaller one `make demo` runs."""

SUITE = (
    "paper",
    "head-on",
    "behind",
    "staggered",
    "door",
    "corridor",
    "sparse-field",
    "dense-field",
    "u-trap",
    "split-rejoin",
    "squeeze",
)

DEMO = ("paper", "head-on", "behind")

#: Trap layouts where a reactive law stops at a concave obstacle (issue 24): a separate suite, so
#: that the default ``flocking compare`` (``SUITE``) keeps its size and its tables; compare them
#: with and without ``--set guidance.global=...`` (benchmarks/guidance.py).
TRAPS = ("u-trap", "dense-field", "wall-across", "pocket")
