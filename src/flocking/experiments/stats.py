"""Summary statistics for comparing algorithms over seeds (pure functions).

Intervals returned here are ``(estimate, lo, hi)`` tuples. Summary rows store an
estimate under the metric name ``m`` and its interval under ``m_lo`` / ``m_hi``;
:func:`summary_markdown` renders such a triple as ``123.4 [120.1, 126.0]``.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats as _sps

__all__ = [
    "compare_paired",
    "format_number",
    "mean_ci",
    "paired_ratio_ci",
    "success_rate",
    "summarize",
    "summary_markdown",
]

NAN = math.nan
MISSING = "—"


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level!r}")


def _as_float_array(x: Iterable[Any]) -> np.ndarray:
    values = [NAN if v is None else v for v in x]
    return np.asarray(values, dtype=float).ravel()


def mean_ci(x: Iterable[float], level: float = 0.95) -> tuple[float, float, float]:
    """Sample mean with a two-sided Student-t confidence interval.

    Parameters
    ----------
    x : iterable of float
        Samples; NaN and ``None`` are dropped.
    level : float, default 0.95
        Confidence level.

    Returns
    -------
    mean, lo, hi : float
        With one sample, ``(x, nan, nan)``; with none, all NaN.
    """
    _check_level(level)
    arr = _as_float_array(x)
    arr = arr[~np.isnan(arr)]
    n = arr.size
    if n == 0:
        return NAN, NAN, NAN
    mean = float(arr.mean())
    if n == 1:
        return mean, NAN, NAN
    sem = float(arr.std(ddof=1)) / math.sqrt(n)
    half = float(_sps.t.ppf(0.5 + level / 2.0, df=n - 1)) * sem
    return mean, mean - half, mean + half


def paired_ratio_ci(
    a: Iterable[float], b: Iterable[float], level: float = 0.95
) -> tuple[float, float, float]:
    """Ratio ``a / b`` of paired positive samples with a confidence interval.

    The ratio is estimated as the geometric mean of the per-pair ratios
    ``a_i / b_i`` and the interval is a Student-t interval on ``log(a_i / b_i)``
    mapped back with ``exp``. Working on log ratios makes the estimate
    multiplicative and symmetric (swapping ``a`` and ``b`` inverts the ratio and
    its interval exactly), suits positive, right-skewed metrics such as times or
    energies, and uses the pairing (same seed) to cancel seed-to-seed variation.
    It assumes log ratios are roughly normal; it estimates the typical ratio,
    not the ratio of arithmetic means.

    Parameters
    ----------
    a, b : iterable of float
        Paired samples of equal length (``a[i]`` and ``b[i]`` share a seed).
        Pairs where either value is NaN, infinite or not positive are dropped.
    level : float, default 0.95
        Confidence level.

    Returns
    -------
    ratio, lo, hi : float
        With one valid pair, ``(ratio, nan, nan)``; with none, all NaN.

    Raises
    ------
    ValueError
        If ``a`` and ``b`` differ in length.
    """
    _check_level(level)
    xa, xb = _as_float_array(a), _as_float_array(b)
    if xa.shape != xb.shape:
        raise ValueError(f"paired samples differ in length: {xa.size} vs {xb.size}")
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(xa) & np.isfinite(xb) & (xa > 0) & (xb > 0)
    log_ratio = np.log(xa[keep]) - np.log(xb[keep])
    m, lo, hi = mean_ci(log_ratio, level)
    return math.exp(m), math.exp(lo), math.exp(hi)


def success_rate(flags: Iterable[Any], level: float = 0.95) -> tuple[float, float, float]:
    """Proportion of successes with a Wilson score interval.

    Parameters
    ----------
    flags : iterable of bool or {0, 1}
        Outcomes; ``None`` and NaN are dropped.
    level : float, default 0.95
        Confidence level.

    Returns
    -------
    rate, lo, hi : float
        All NaN when there are no outcomes.

    Raises
    ------
    ValueError
        If a flag is not boolean-like (0/1).
    """
    _check_level(level)
    arr = _as_float_array(flags)
    arr = arr[~np.isnan(arr)]
    if not np.all((arr == 0) | (arr == 1)):
        raise ValueError("success flags must be booleans or 0/1")
    n = arr.size
    if n == 0:
        return NAN, NAN, NAN
    p = float(arr.mean())
    z = float(_sps.norm.ppf(0.5 + level / 2.0))
    z2n = z * z / n
    denom = 1.0 + z2n
    centre = (p + z2n / 2.0) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n)) / denom
    return p, max(0.0, centre - half), min(1.0, centre + half)


# ------------------------------------------------------------------ grouping


def _is_ok(row: Mapping[str, Any]) -> bool:
    return row.get("status", "ok") == "ok"


def _column(rows: Sequence[Mapping[str, Any]], key: str) -> list[Any]:
    values = []
    for row in rows:
        value = row.get(key)
        if isinstance(value, str):
            raise TypeError(f"column {key!r} holds a string ({value!r}), expected a number")
        values.append(value)
    return values


def _group(
    rows: Iterable[Mapping[str, Any]], by: Sequence[str]
) -> dict[tuple[Hashable, ...], list[Mapping[str, Any]]]:
    groups: dict[tuple[Hashable, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(k) for k in by), []).append(row)
    return groups


def _put(out: dict[str, Any], name: str, triple: tuple[float, float, float], n: int) -> None:
    out[name], out[f"{name}_lo"], out[f"{name}_hi"] = triple
    out[f"{name}_n"] = n


def summarize(
    rows: Iterable[Mapping[str, Any]],
    by: Sequence[str],
    metrics: Sequence[str] = (),
    *,
    success: Sequence[str] = (),
    level: float = 0.95,
) -> list[dict[str, Any]]:
    """Group rows and summarise each group with :func:`mean_ci` and :func:`success_rate`.

    Parameters
    ----------
    rows : iterable of Mapping
        Run rows, e.g. from :func:`~flocking.experiments.executor.run_tasks`.
        Rows with a ``"status"`` other than ``"ok"`` are counted in
        ``n_failed`` and otherwise ignored.
    by : sequence of str
        Grouping keys (a missing key groups as ``None``).
    metrics : sequence of str
        Numeric columns summarised by mean and t-interval (missing/None → NaN).
    success : sequence of str
        Boolean columns summarised by success rate and Wilson interval.
    level : float, default 0.95
        Confidence level.

    Returns
    -------
    list of dict
        One row per group, in order of first appearance, with the ``by`` keys,
        ``n`` (ok runs), ``n_failed``, and for each column ``c``: ``c``,
        ``c_lo``, ``c_hi`` and ``c_n`` (non-missing values used).
    """
    _check_level(level)
    out = []
    for key, group in _group(rows, by).items():
        ok = [row for row in group if _is_ok(row)]
        summary: dict[str, Any] = dict(zip(by, key, strict=True))
        summary["n"] = len(ok)
        summary["n_failed"] = len(group) - len(ok)
        for name in metrics:
            values = _as_float_array(_column(ok, name))
            _put(summary, name, mean_ci(values, level), int(np.sum(~np.isnan(values))))
        for name in success:
            values = _as_float_array(_column(ok, name))
            _put(summary, name, success_rate(values, level), int(np.sum(~np.isnan(values))))
        out.append(summary)
    return out


def compare_paired(
    rows: Iterable[Mapping[str, Any]],
    by: Sequence[str],
    arm: str,
    baseline: Hashable,
    metrics: Sequence[str],
    *,
    pair_on: Sequence[str] = ("seed",),
    level: float = 0.95,
) -> list[dict[str, Any]]:
    """Paired ratios of each arm against a baseline arm, per group.

    Within each group of ``by`` keys, rows of every arm (value of ``rows[arm]``)
    are paired with the baseline's rows sharing the same ``pair_on`` values
    (typically the seed) and :func:`paired_ratio_ci` is applied per metric.

    Parameters
    ----------
    rows : iterable of Mapping
        Run rows; rows whose ``"status"`` is not ``"ok"`` are dropped (and so
        are their pairs).
    by : sequence of str
        Grouping keys, e.g. ``("scenario",)``; must not contain ``arm``.
    arm : str
        Key that identifies the compared variant, e.g. ``"algorithm"``.
    baseline : hashable
        Value of ``arm`` used as the denominator.
    metrics : sequence of str
        Positive numeric columns.
    pair_on : sequence of str, default ("seed",)
        Keys that identify a pair.
    level : float, default 0.95
        Confidence level.

    Returns
    -------
    list of dict
        One row per (group, non-baseline arm) with the ``by`` keys, ``arm``,
        ``"baseline"``, ``n_pairs``, and for each metric ``m``: ``m_ratio``,
        ``m_ratio_lo``, ``m_ratio_hi``, ``m_ratio_n`` (valid pairs used).

    Raises
    ------
    ValueError
        If ``arm`` is in ``by`` or two rows of one arm share a pair key.
    """
    _check_level(level)
    if arm in by or arm in pair_on:
        raise ValueError(f"arm key {arm!r} must not be in by or pair_on")
    out = []
    for key, group in _group((r for r in rows if _is_ok(r)), by).items():
        arms: dict[Hashable, dict[tuple[Hashable, ...], Mapping[str, Any]]] = {}
        for row in group:
            pair_key = tuple(row.get(k) for k in pair_on)
            per_arm = arms.setdefault(row.get(arm), {})
            if pair_key in per_arm:
                where = dict(zip(pair_on, pair_key, strict=True))
                raise ValueError(f"two rows with {arm}={row.get(arm)!r} share {where}")
            per_arm[pair_key] = row
        base = arms.get(baseline, {})
        for value, by_pair in arms.items():
            if value == baseline:
                continue
            common = [k for k in by_pair if k in base]
            result: dict[str, Any] = dict(zip(by, key, strict=True))
            result[arm] = value
            result["baseline"] = baseline
            result["n_pairs"] = len(common)
            for name in metrics:
                a = _as_float_array(_column([by_pair[k] for k in common], name))
                b = _as_float_array(_column([base[k] for k in common], name))
                with np.errstate(invalid="ignore"):
                    n_valid = int(np.sum(np.isfinite(a) & np.isfinite(b) & (a > 0) & (b > 0)))
                _put(result, f"{name}_ratio", paired_ratio_ci(a, b, level), n_valid)
            out.append(result)
    return out


# ------------------------------------------------------------------ Markdown


def _decimals(x: float, digits: int) -> int | None:
    """Decimals giving ``digits`` significant digits, or None for scientific notation."""
    ax = abs(x)
    if ax == 0:
        return 0
    if ax < 1e-3 or ax >= 1e6:
        return None
    return max(0, digits - 1 - math.floor(math.log10(ax)))


def _fmt(x: float, decimals: int | None, digits: int) -> str:
    if not math.isfinite(x):
        return MISSING if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if decimals is None:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{decimals}f}"


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )


def format_number(value: Any, digits: int = 4) -> str:
    """Format one cell: integers as is, floats to ``digits`` significant digits.

    Parameters
    ----------
    value : Any
        Number, string, bool or None (None and NaN render as ``—``).
    digits : int, default 4
        Significant digits for floats; scientific notation below 1e-3 or from 1e6.

    Returns
    -------
    str
    """
    if value is None:
        return MISSING
    if isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_):
        return str(int(value))
    if _is_number(value):
        x = float(value)
        return _fmt(x, _decimals(x, digits) if math.isfinite(x) else 0, digits)
    return str(value)


def _format_cell(row: Mapping[str, Any], key: str, digits: int) -> str:
    value = row.get(key)
    lo, hi = row.get(f"{key}_lo"), row.get(f"{key}_hi")
    has_interval = _is_number(lo) and _is_number(hi) and _is_number(value)
    if not has_interval or not (math.isfinite(float(lo)) and math.isfinite(float(hi))):
        return format_number(value, digits)
    x = float(value)
    if not math.isfinite(x):
        return format_number(value, digits)
    dec = _decimals(x, digits)
    if x == 0:
        # a zero estimate has no digits to borrow: take the interval's (0 of 10 is [0, 0.2775])
        widest = max(abs(float(lo)), abs(float(hi)))
        dec = _decimals(widest, digits) if widest != 0 else 0
    if dec is None:
        return f"{_fmt(x, None, digits)} [{_fmt(lo, None, digits)}, {_fmt(hi, None, digits)}]"
    return (
        f"{_fmt(x, dec, digits)} [{_fmt(float(lo), dec, digits)}, {_fmt(float(hi), dec, digits)}]"
    )


def _escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def summary_markdown(
    summary_rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str | tuple[str, str]],
    *,
    digits: int = 4,
) -> str:
    """Render summary rows as a Markdown table.

    Parameters
    ----------
    summary_rows : sequence of Mapping
        Rows, e.g. from :func:`summarize` or :func:`compare_paired`.
    columns : sequence of str or (key, header)
        Columns to show. A column ``c`` whose row also has finite ``c_lo`` and
        ``c_hi`` is rendered as ``estimate [lo, hi]``, with the interval at the
        estimate's number of decimals.
    digits : int, default 4
        Significant digits of estimates.

    Returns
    -------
    str
        The table, one line per row, ending with a newline. Numeric columns
        are right-aligned.
    """
    specs = [(c, c) if isinstance(c, str) else (c[0], c[1]) for c in columns]
    if not specs:
        raise ValueError("no columns to render")
    header = "| " + " | ".join(_escape(h) for _, h in specs) + " |"
    aligns = []
    for key, _ in specs:
        numeric = any(_is_number(row.get(key)) for row in summary_rows)
        aligns.append("---:" if numeric else "---")
    lines = [header, "| " + " | ".join(aligns) + " |"]
    for row in summary_rows:
        cells = [_escape(_format_cell(row, key, digits)) for key, _ in specs]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
