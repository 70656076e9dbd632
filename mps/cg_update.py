"""The CG's start and its iteration's vector update, shared by the SSOR CG (pressure.pcg) and the deflated CG
(deflation.pcg_deflated_solve), both in Eisenstat's form on the split system: one home for the
loop every solve of the step runs (inlined: the same operations in the same order as the loop
written out in each, so the same numbers)."""

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def update_and_norm(n, alpha, p, q, xh, r, dtl):
    """xh += alpha p, r -= alpha q over n rows; returns the new r^T Dt r (dtl = Dt's diagonal),
    summed in two partial sums (even and odd rows): the add chain is this loop's bottleneck."""
    rz0 = 0.0
    rz1 = 0.0
    for k in range(0, n - 1, 2):
        xh[k] += alpha * p[k]
        xh[k + 1] += alpha * p[k + 1]
        r0 = r[k] - alpha * q[k]
        r1 = r[k + 1] - alpha * q[k + 1]
        r[k] = r0
        r[k + 1] = r1
        rz0 += r0 * dtl[k] * r0
        rz1 += r1 * dtl[k + 1] * r1
    if n % 2:
        k = n - 1
        xh[k] += alpha * p[k]
        r0 = r[k] - alpha * q[k]
        r[k] = r0
        rz0 += r0 * dtl[k] * r0
    return rz0 + rz1


@njit(cache=True, inline="always")
def split_start(n, u_start, u_col, u_val, a_diag, b, x, omega, dtl, inv_dt, kk, r, xh):
    """The start of the CG on the split system: Dt = D / omega (dtl), its inverse (inv_dt),
    K = D - 2 Dt (kk), r = b - A x (the symmetric product from the upper storage) and
    xhat = (Dt + U) x (xh), over n rows."""
    for k in range(n):
        dtl[k] = a_diag[k] / omega
        inv_dt[k] = omega / a_diag[k]
        kk[k] = a_diag[k] - 2.0 * dtl[k]
        r[k] = b[k] - a_diag[k] * x[k]
    for k in range(n):
        s = 0.0
        xk = x[k]
        for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
            j = np.uint64(u_col[a])
            s += u_val[a] * x[j]
            r[j] -= u_val[a] * xk
        r[k] -= s
        xh[k] = dtl[k] * xk + s
