"""The Poisson system's bodies: its connected blocks, each a system of its own.

Two non-surface particles are in one body when a chain of interacting
non-surface pairs joins them (the anchor check's union-find,
pressure.classify*). Different bodies do not couple: the matrix is block
diagonal, one block a body, and a droplet's pressure is a solve of its own
block alone. body_rows numbers the rows body by body and body_block builds each
body's block, so that a CG can run on each block (pressure.pcg_by_body,
Numerics.cg_per_body): bodies in the order of their first row, rows and each
row's entries in their own order, columns counted from the body's first row.
So a body's block is the same numbers, in the same order, wherever the other
bodies are: the serial and the threaded step (pressure_par.solve_pressure_par)
solve it alike.
"""

from numba import njit

from .buckets import counting_sort
from .clusters import _find


@njit(cache=True)
def label_bodies(n_rows, particle_of, parent, lab, body_of):
    """body_of[k]: the body of row k, bodies numbered in the order of their first row
    (lab: scratch of n particles). Returns the number of bodies."""
    for k in range(n_rows):
        lab[_find(parent, particle_of[k])] = -1
    n_bodies = 0
    for k in range(n_rows):
        root = _find(parent, particle_of[k])
        if lab[root] < 0:
            lab[root] = n_bodies
            n_bodies += 1
        body_of[k] = lab[root]
    return n_bodies


@njit(cache=True)
def body_rows(n_rows, n_bodies, body_of, u_start, bstart, cursor, perm, new_of, n_start):
    """The rows body by body: body b is new rows bstart[b]:bstart[b + 1], perm the old row of
    each new row and new_of its inverse, n_start[m] where new row m's entries begin (each row
    keeps its entries, body_block writes them). cursor: scratch of n_bodies."""
    counting_sort(body_of, n_rows, n_bodies, bstart, cursor, perm)
    n_start[0] = 0
    for m in range(n_rows):
        k = perm[m]
        new_of[k] = m
        n_start[m + 1] = n_start[m] + u_start[k + 1] - u_start[k]


@njit(cache=True)
def body_block(lo, hi, perm, new_of, n_start, u_start, u_col, u_val, a_diag, rhs, x, n_col, n_val,
               dn, bn, xn):
    """One body's system in body_rows' numbering (new rows lo:hi): its upper triangle in
    (n_start, n_col, n_val), a column counted from the body's first new row (entries within
    a body only: bodies do not couple), and its diagonal, right-hand side and start in dn,
    bn, xn. The serial and the threaded solve (pressure.pcg_by_body,
    pressure_par.pcg_bodies_par) both build their blocks here."""
    for m in range(lo, hi):
        k = perm[m]
        e = n_start[m]
        for a in range(u_start[k], u_start[k + 1]):
            n_col[e] = new_of[u_col[a]] - lo
            n_val[e] = u_val[a]
            e += 1
        dn[m] = a_diag[k]
        bn[m] = rhs[k]
        xn[m] = x[k]
