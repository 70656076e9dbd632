"""Least-squares lines and logarithms that depend on the data alone (mps/linefit.py)."""

import math

import numpy as np

from mps.linefit import line_fit, log, log10


def test_exact_line_and_polyfit_agreement():
    x = np.array([0.5, 1.0, 2.0, 4.0])
    assert line_fit(x, 3.0 - 0.25 * x) == (-0.25, 3.0)
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.uniform(-3, 3, 30)
        y = 1.7 * x - 0.4 + rng.normal(scale=0.1, size=30)
        s, i = line_fit(x, y)
        ps, pi = np.polyfit(x, y, 1)
        assert abs(s - ps) <= 1e-12 * abs(ps) and abs(i - pi) <= 1e-12 * max(abs(pi), 1.0)


def test_the_same_bits_in_any_order_of_the_points():
    # exactly rounded sums: the answer does not depend on the order of the data (nor on a
    # BLAS build), which np.polyfit does not promise
    rng = np.random.default_rng(7)
    x = rng.uniform(0, 1, 200)
    y = np.sin(7 * x) + rng.normal(scale=0.3, size=200)
    ref = line_fit(x, y)
    for _ in range(10):
        p = rng.permutation(200)
        assert line_fit(x[p], y[p]) == ref


def test_no_line_gives_nan_and_bad_input_an_error():
    assert all(math.isnan(v) for v in line_fit([1.0], [2.0]))
    assert all(math.isnan(v) for v in line_fit([2.0, 2.0, 2.0], [1.0, 2.0, 3.0]))
    try:
        line_fit([1.0, 2.0], [1.0])
    except ValueError as e:
        assert "2 x values and 1 y values" in str(e)
    else:
        raise AssertionError("mismatched lengths accepted")


def test_logarithms_as_numpy_gives_them():
    v = np.array([[1e-3, 1.0], [10.0, 2.5]])
    assert log(v).shape == (2, 2) and np.allclose(log(v), np.log(v), rtol=1e-15, atol=0)
    assert log10(100.0)[()] == 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        for f, g in ((log, np.log), (log10, np.log10)):
            special = np.array([0.0, -1.0, np.inf, np.nan])
            assert np.array_equal(f(special), g(special), equal_nan=True)
