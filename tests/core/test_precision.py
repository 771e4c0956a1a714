"""The precision policy of committed outputs (``workbench.precision``): digits round-off cannot reach."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from workbench.precision import (REPORT_FLOOR, SIGNIFICANT_DIGITS, ZERO_RTOL, below, csv_text,
                                 difference, format_float, quantize, quantize_frame,
                                 relative_change, round_significant)

RNG = np.random.default_rng(21)


def _away_from_ties(x: np.ndarray, digits: int, margin: float = 1e-9) -> np.ndarray:
    """The values whose rounding to ``digits`` cannot flip under a relative change of ``margin``."""
    m = np.abs(x) / 10.0 ** (np.floor(np.log10(np.abs(x))) - digits + 1)  # mantissa, in units
    frac = m - np.floor(m)
    return np.abs(frac - 0.5) > margin * m + 1e-6


def test_round_significant_keeps_six_digits_and_has_no_negative_zero():
    x = np.array([123456.789, -0.000123456789, 1.0, 0.0, -0.0, np.nan, np.inf, 9.9999996])
    r = round_significant(x)
    assert r[0] == 123457.0 and r[1] == -0.000123457 and r[2] == 1.0 and r[7] == 10.0
    assert np.signbit(r[3]) == np.signbit(r[4]) == False  # noqa: E712  -0 is written as 0
    assert np.isnan(r[5]) and np.isinf(r[6])
    # at most half a unit of the sixth digit away
    finite = np.isfinite(x) & (x != 0)
    assert np.all(np.abs(r[finite] - x[finite]) <= 0.5 * 10.0 ** (np.floor(np.log10(np.abs(x[finite]))) - 5) * (1 + 1e-12))


def test_a_round_off_perturbation_leaves_the_written_table_unchanged():
    """1e-12 relative (the size of another CPU's round-off) never reaches the sixth digit of a
    value that is not within 1e-9 of a rounding tie; the same text is written."""
    x = 10.0 ** RNG.uniform(-8, 8, 5000) * RNG.choice([-1, 1], 5000)
    x = x[_away_from_ties(x, SIGNIFICANT_DIGITS)]
    y = x * (1 + 1e-12 * RNG.standard_normal(len(x)))
    assert csv_text(pd.DataFrame({"v": x})) == csv_text(pd.DataFrame({"v": y}))


def test_differences_of_identical_runs_are_written_as_zero():
    a = 0.0165831325692
    noise = a * (1 + 3e-13)
    assert difference(a, noise) == 0.0 and relative_change(a, noise) == 0.0
    assert format_float(relative_change(a, noise)) == "0"
    # a real difference (1e-6 relative) is kept, with its sign
    assert difference(a, a * (1 - 1e-6)) == pytest.approx(a * 1e-6, rel=1e-6)
    assert relative_change(a, a * (1 - 1e-6)) == pytest.approx(1e-4, rel=1e-6)
    assert np.isnan(relative_change(0.0, 1.0))
    assert ZERO_RTOL == 1e-9


def test_quantize_puts_a_column_on_the_grid_of_its_largest_value():
    x = np.array([65.1234567, 1e-13, -3e-14, 0.5, np.nan])
    q = quantize(x)
    assert q[0] == pytest.approx(65.1235, abs=1e-12)
    assert q[1] == 0.0 and q[2] == 0.0 and not np.signbit(q[2])  # round-off next to 65 m
    assert q[3] == 0.5 and np.isnan(q[4])
    # the grid is 1e-4 here (six digits of 65.1235): every value is a multiple of it
    assert np.allclose(np.round(q[:4] / 1e-4) * 1e-4, q[:4], rtol=0, atol=1e-15)
    # a column of zeros and an all-NaN column pass unchanged
    assert np.all(quantize(np.zeros(3)) == 0) and np.all(np.isnan(quantize([np.nan, np.nan])))


def test_quantize_frame_is_invariant_under_round_off_and_keeps_non_floats():
    n = 400
    df = pd.DataFrame({"case": ["a"] * n, "step": np.arange(n), "ok": np.ones(n, bool),
                       "px": RNG.uniform(-50, 50, n), "wz": RNG.uniform(-3e-3, 3e-3, n)})
    noisy = df.assign(px=df["px"] * (1 + 1e-13 * RNG.standard_normal(n)),
                      wz=df["wz"] + 1e-17 * RNG.standard_normal(n))
    a, b = quantize_frame(df), quantize_frame(noisy)
    assert list(a.dtypes) == list(df.dtypes)
    assert a[["case", "step", "ok"]].equals(df[["case", "step", "ok"]])
    # values within 1e-9 of a rounding tie of their grid may flip by one unit; no other may
    for col in ("px", "wz"):
        grid = 10.0 ** (np.floor(np.log10(np.abs(df[col]).max())) - SIGNIFICANT_DIGITS + 1)
        units = df[col].to_numpy() / grid
        clear = np.abs(units - np.floor(units) - 0.5) > 1e-6
        assert np.array_equal(a[col].to_numpy()[clear], b[col].to_numpy()[clear])
        assert np.max(np.abs(a[col] - b[col])) <= grid * (1 + 1e-9)


def test_csv_text_formats_floats_in_every_column_and_nan_as_empty():
    df = pd.DataFrame({"metric": ["rms roll", "entry time"], "value": [0.0165831325692, 194.0],
                       "mixed": [1.23456789e-5, "n/a"], "n": [3, 4], "gap": [float("nan"), -0.0]})
    lines = csv_text(df).splitlines()
    assert lines[1] == "rms roll,0.0165831,1.23457e-05,3,"
    assert lines[2] == "entry time,194,n/a,4,0"


def test_negligible_deviations_are_reported_as_a_bound():
    assert below(6.4e-12) == below(7.9e-12) == f"< {REPORT_FLOOR:.0e}"
    assert below(2.5e-7) == "2.5e-07"
