"""The CG iteration's vector update, shared by the SSOR CG (pressure.pcg) and the deflated CG
(deflation.pcg_deflated_solve), both in Eisenstat's form on the split system: one home for the
loop every solve of the step runs (inlined: the same operations in the same order as the loop
written out in each, so the same numbers)."""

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
