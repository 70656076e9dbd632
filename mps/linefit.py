"""Least-squares straight lines and logarithms that give the same bits on every machine.

np.polyfit solves through LAPACK (numpy's OpenBLAS), whose kernels are chosen
for the CPU at run time, and numpy's log / log10 are vectorised per CPU too: the
same data gave contact angles, drifts and fit slopes that differed in their last
bits from one machine to the next (an AVX-512 host against an AVX2 one), so the
study's tables were not reproducible bit for bit across machines. Here the sums
are exactly rounded (math.fsum) and the logarithms are the C library's, one
value at a time: the answer depends on the data alone.
"""

import math

import numpy as np


def line_fit(x, y):
    """(slope, intercept) of the least-squares line y = intercept + slope x.

    NaN, NaN with fewer than two points or when every x is the same (no line)."""
    xs = [float(v) for v in np.asarray(x, dtype=float).ravel()]
    ys = [float(v) for v in np.asarray(y, dtype=float).ravel()]
    if len(xs) != len(ys):
        raise ValueError(f"line_fit: {len(xs)} x values and {len(ys)} y values")
    n = len(xs)
    if n < 2:
        return math.nan, math.nan
    mx = math.fsum(xs) / n
    my = math.fsum(ys) / n
    sxx = math.fsum((a - mx) * (a - mx) for a in xs)
    if not sxx > 0.0:
        return math.nan, math.nan
    sxy = math.fsum((a - mx) * (b - my) for a, b in zip(xs, ys, strict=True))
    slope = sxy / sxx
    return slope, my - slope * mx


def _elementwise(f, values):
    """f of each value, with numpy's answers where f has none: -inf at 0, inf at inf,
    NaN below 0 and at NaN."""
    a = np.asarray(values, dtype=float)
    out = np.empty(a.shape)
    flat = out.reshape(-1)
    for i, v in enumerate(a.ravel().tolist()):
        if 0.0 < v < math.inf:
            flat[i] = f(v)
        elif v == 0.0:
            flat[i] = -math.inf
        elif v == math.inf:
            flat[i] = math.inf
        else:
            flat[i] = math.nan
    return out


def log(values):
    """Natural logarithms, element by element (math.log), in the shape of values."""
    return _elementwise(math.log, values)


def log10(values):
    """Base-10 logarithms, element by element (math.log10), in the shape of values."""
    return _elementwise(math.log10, values)
