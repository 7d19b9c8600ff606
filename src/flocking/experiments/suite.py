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
