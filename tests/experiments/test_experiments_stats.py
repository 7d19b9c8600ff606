"""Tests for the comparison statistics and Markdown rendering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import optimize
from scipy import stats as sps

from flocking.experiments import (
    compare_paired,
    format_number,
    mean_ci,
    paired_ratio_ci,
    success_rate,
    summarize,
    summary_markdown,
)

nan = math.nan


# ------------------------------------------------------------------ mean_ci


def test_mean_ci_matches_scipy_t_interval() -> None:
    x = [2.1, 3.4, 1.9, 5.0, 4.2, 3.3, 2.8]
    m, lo, hi = mean_ci(x, level=0.9)
    ref_lo, ref_hi = sps.t.interval(0.9, df=len(x) - 1, loc=np.mean(x), scale=sps.sem(x))
    assert m == pytest.approx(np.mean(x))
    assert (lo, hi) == pytest.approx((ref_lo, ref_hi), rel=1e-12)


def test_mean_ci_known_values() -> None:
    # mean 3, sd sqrt(2.5), t_{0.975, 4} = 2.776445 -> half width 1.963243
    assert mean_ci([1, 2, 3, 4, 5]) == pytest.approx((3.0, 1.036757, 4.963243), abs=1e-6)


def test_mean_ci_nan_and_small_samples() -> None:
    m, lo, hi = mean_ci([1.0, nan, 3.0, None])
    assert m == 2.0
    assert (lo, hi) == pytest.approx(sps.t.interval(0.95, 1, loc=2.0, scale=1.0))
    assert mean_ci([5.0, nan])[0] == 5.0 and all(map(math.isnan, mean_ci([5.0, nan])[1:]))
    assert all(map(math.isnan, mean_ci([])))
    assert all(map(math.isnan, mean_ci([nan, nan])))
    with pytest.raises(ValueError):
        mean_ci([1, 2], level=1.5)


def test_mean_ci_constant_sample_has_zero_width() -> None:
    assert mean_ci([4.0, 4.0, 4.0]) == (4.0, 4.0, 4.0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=30))
def test_mean_ci_contains_mean(x: list[float]) -> None:
    m, lo, hi = mean_ci(x)
    assert lo <= m + 1e-9 * (1 + abs(m)) and m <= hi + 1e-9 * (1 + abs(m))


# ------------------------------------------------------------------ paired ratio


def test_paired_ratio_exact_and_symmetric() -> None:
    b = np.array([1.0, 2.0, 4.0, 8.0])
    r, lo, hi = paired_ratio_ci(0.5 * b, b)
    assert (r, lo, hi) == pytest.approx((0.5, 0.5, 0.5))
    a = np.array([1.2, 1.9, 4.5, 7.0, 3.3])
    b = np.array([1.0, 2.0, 4.0, 8.0, 3.0])
    r1, lo1, hi1 = paired_ratio_ci(a, b)
    r2, lo2, hi2 = paired_ratio_ci(b, a)
    assert r1 == pytest.approx(1 / r2) and lo1 == pytest.approx(1 / hi2)
    assert hi1 == pytest.approx(1 / lo2)
    assert r1 == pytest.approx(np.exp(np.mean(np.log(a / b))))


def test_paired_ratio_drops_bad_pairs() -> None:
    a = [2.0, nan, 3.0, -1.0, 4.0, 0.0]
    b = [1.0, 1.0, nan, 1.0, 2.0, 1.0]
    r, lo, hi = paired_ratio_ci(a, b)
    assert (r, lo, hi) == pytest.approx((2.0, 2.0, 2.0))
    r, lo, hi = paired_ratio_ci([2.0, nan], [1.0, 1.0])
    assert r == 2.0 and math.isnan(lo) and math.isnan(hi)
    assert all(map(math.isnan, paired_ratio_ci([nan], [1.0])))
    with pytest.raises(ValueError, match="length"):
        paired_ratio_ci([1.0, 2.0], [1.0])


def test_paired_ratio_coverage() -> None:
    """The 95 % interval covers the true ratio ~95 % of the time."""
    rng = np.random.default_rng(20240601)
    true_ratio, reps, n = 0.8, 400, 12
    covered = 0
    for _ in range(reps):
        seed_effect = rng.lognormal(mean=2.0, sigma=1.0, size=n)  # shared by the pair
        b = seed_effect * rng.lognormal(0.0, 0.2, size=n)
        a = true_ratio * seed_effect * rng.lognormal(0.0, 0.2, size=n)
        _, lo, hi = paired_ratio_ci(a, b)
        covered += lo <= true_ratio <= hi
    rate = covered / reps
    # Binomial sd at p=0.95, n=400 is ~0.011; allow ~3 sd.
    assert 0.915 <= rate <= 0.985, rate


def test_paired_ratio_interval_is_narrower_than_unpaired() -> None:
    rng = np.random.default_rng(1)
    seed_effect = rng.lognormal(2.0, 1.0, size=20)
    a, b = 0.8 * seed_effect * rng.lognormal(0, 0.05, 20), seed_effect
    _, lo, hi = paired_ratio_ci(a, b)
    assert lo < 0.8 < hi and hi / lo < 1.1


# ------------------------------------------------------------------ success rate


@pytest.mark.parametrize(
    ("k", "n", "expected"),
    [
        # Wilson 95 % intervals (z = 1.959964), computed independently.
        (0, 10, (0.0, 0.0, 0.27753)),
        (5, 10, (0.5, 0.23659, 0.76341)),
        (8, 10, (0.8, 0.49016, 0.94332)),
        (10, 10, (1.0, 0.72247, 1.0)),
    ],
)
def test_wilson_known_values(k: int, n: int, expected: tuple[float, float, float]) -> None:
    flags = [True] * k + [False] * (n - k)
    assert success_rate(flags) == pytest.approx(expected, abs=5e-5)


def test_wilson_matches_score_test_inversion() -> None:
    """Wilson bounds are where the score test |p_hat - p| = z sqrt(p (1 - p) / n) is tight."""
    k, n, level = 81, 263, 0.9
    z = sps.norm.ppf(0.5 + level / 2)
    p_hat = k / n

    def score(p: float) -> float:
        return (p_hat - p) ** 2 - z * z * p * (1 - p) / n

    lo_ref = optimize.brentq(score, 1e-12, p_hat)
    hi_ref = optimize.brentq(score, p_hat, 1 - 1e-12)
    rate, lo, hi = success_rate([1] * k + [0] * (n - k), level=level)
    assert rate == pytest.approx(p_hat)
    assert (lo, hi) == pytest.approx((lo_ref, hi_ref), abs=1e-10)


def test_success_rate_nan_and_validation() -> None:
    r, lo, hi = success_rate([1, 0, None, nan, True, 1.0])
    assert r == 0.75
    assert (lo, hi) == pytest.approx(success_rate([1, 0, 1, 1])[1:])
    assert all(map(math.isnan, success_rate([])))
    with pytest.raises(ValueError, match="0/1"):
        success_rate([0.5, 1])
    lo99 = success_rate([1, 0, 1, 1], level=0.99)[1]
    assert lo99 < lo


# ------------------------------------------------------------------ grouping


def make_rows() -> list[dict]:
    rows = []
    for scenario in ("open", "forest"):
        for algo, factor in (("os", 1.0), ("fmoa", 0.8)):
            for seed in range(4):
                t = (10.0 + seed) * factor * (2.0 if scenario == "forest" else 1.0)
                rows.append(
                    {
                        "id": f"{scenario}-{algo}-{seed}",
                        "status": "ok",
                        "scenario": scenario,
                        "algorithm": algo,
                        "seed": seed,
                        "time": t,
                        "reached": seed != 0,
                    }
                )
    rows.append({"id": "x", "status": "failed", "scenario": "open", "algorithm": "os", "seed": 9})
    return rows


def test_summarize_groups_in_first_seen_order() -> None:
    summary = summarize(make_rows(), ["scenario", "algorithm"], ["time"], success=["reached"])
    assert [(s["scenario"], s["algorithm"]) for s in summary] == [
        ("open", "os"),
        ("open", "fmoa"),
        ("forest", "os"),
        ("forest", "fmoa"),
    ]
    first = summary[0]
    assert first["n"] == 4 and first["n_failed"] == 1
    assert (first["time"], first["time_lo"], first["time_hi"]) == pytest.approx(
        mean_ci([10, 11, 12, 13])
    )
    assert first["time_n"] == 4
    assert (first["reached"], first["reached_lo"], first["reached_hi"]) == pytest.approx(
        success_rate([0, 1, 1, 1])
    )
    assert summary[3]["time"] == pytest.approx(2 * 0.8 * 11.5)


def test_summarize_missing_values_are_nan() -> None:
    rows = [{"g": 1, "v": 1.0}, {"g": 1, "v": None}, {"g": 1}, {"g": 2, "v": 3.0}]
    summary = summarize(rows, ["g"], ["v"])
    assert summary[0]["n"] == 3 and summary[0]["v_n"] == 1 and summary[0]["v"] == 1.0
    assert math.isnan(summary[0]["v_lo"])
    with pytest.raises(TypeError, match="string"):
        summarize([{"g": 1, "v": "fast"}], ["g"], ["v"])


def test_compare_paired_against_baseline() -> None:
    rows = make_rows()
    rows = [r for r in rows if not (r["algorithm"] == "fmoa" and r["seed"] == 3)]  # unpaired
    out = compare_paired(rows, ["scenario"], "algorithm", "os", ["time"])
    assert [(r["scenario"], r["algorithm"], r["baseline"]) for r in out] == [
        ("open", "fmoa", "os"),
        ("forest", "fmoa", "os"),
    ]
    assert out[0]["n_pairs"] == 3 and out[0]["time_ratio_n"] == 3
    assert (out[0]["time_ratio"], out[0]["time_ratio_lo"], out[0]["time_ratio_hi"]) == (
        pytest.approx((0.8, 0.8, 0.8))
    )
    with pytest.raises(ValueError, match="share"):
        compare_paired(make_rows() + make_rows()[:1], ["scenario"], "algorithm", "os", ["time"])
    with pytest.raises(ValueError, match="must not"):
        compare_paired(rows, ["algorithm"], "algorithm", "os", ["time"])


def test_compare_paired_without_baseline_gives_nan() -> None:
    rows = [{"g": 1, "arm": "b", "seed": 0, "v": 1.0}]
    (out,) = compare_paired(rows, ["g"], "arm", "a", ["v"])
    assert out["n_pairs"] == 0 and math.isnan(out["v_ratio"])


# ------------------------------------------------------------------ Markdown


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (123.4, "123.4"),
        (0.81234, "0.8123"),
        (12.3456, "12.35"),
        (1234.5, "1234"),
        (0.0, "0"),
        (2.5e-5, "2.500e-05"),
        (3.2e7, "3.200e+07"),
        (7, "7"),
        (np.int64(7), "7"),
        (nan, "—"),
        (None, "—"),
        (True, "True"),
        ("open", "open"),
    ],
)
def test_format_number(value, text: str) -> None:
    assert format_number(value) == text


def test_summary_markdown_table() -> None:
    rows = [
        {"algo": "os", "n": 20, "time": 123.4, "time_lo": 120.1, "time_hi": 126.0},
        {"algo": "fm|oa", "n": 1, "time": 99.87, "time_lo": nan, "time_hi": nan},
        {"algo": "x", "n": 0, "time": nan, "time_lo": nan, "time_hi": nan},
    ]
    text = summary_markdown(rows, ["algo", "n", ("time", "time to goal [s]")])
    assert text.splitlines() == [
        "| algo | n | time to goal [s] |",
        "| --- | ---: | ---: |",
        "| os | 20 | 123.4 [120.1, 126.0] |",
        "| fm\\|oa | 1 | 99.87 |",
        "| x | 0 | — |",
    ]
    assert text.endswith("\n")


def test_summary_markdown_from_summarize() -> None:
    summary = summarize(make_rows(), ["scenario", "algorithm"], ["time"], success=["reached"])
    text = summary_markdown(summary, ["scenario", "algorithm", "n", "time", "reached"])
    lines = text.splitlines()
    assert len(lines) == 2 + 4
    m, lo, hi = mean_ci([10, 11, 12, 13])
    assert f"| open | os | 4 | {m:.2f} [{lo:.2f}, {hi:.2f}] | 0.75" in lines[2]
    with pytest.raises(ValueError):
        summary_markdown(summary, [])


def test_a_zero_success_rate_keeps_its_upper_bound_in_the_table():
    from flocking.experiments.stats import success_rate, summary_markdown

    rate, lo, hi = success_rate([False] * 10)
    assert (rate, lo) == (0.0, 0.0) and hi == pytest.approx(0.2775, abs=1e-4)
    row = {"s": rate, "s_lo": lo, "s_hi": hi}
    assert summary_markdown([row], ["s"]).splitlines()[-1] == "| 0.0000 [0.0000, 0.2775] |"
