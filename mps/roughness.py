"""Hattori's roughness k of each particle: one constant, or the k of its cluster's size.

The wall friction rate of particle i is gamma_i = fric_i Z(r_iw), fric_i = 4 d nu k_i /
(lambda0 n0) (eq. 16). With the constant model (the paper's) every fric_i is the
run's one value. With the size model (docs/design.md "A size-aware k") k_i is looked
up from the size N of the cluster i belongs to, in a table of (log N, log k) nodes
for the run's l0 built from the calibration map (mps.k_map): a droplet of N
particles slides as the reference resolution's droplet of its volume would. The
clusters are the droplet's own (particles closer than re, mps.clusters), relabelled
whenever the neighbour list is rebuilt: every creation, removal and any move past
the skin, so a merge or a split changes the k of its particles within a few steps.
"""

import math

import numpy as np
from numba import njit

from .clusters import label_clusters

# rows of a size table (3, m): log N of the nodes (ascending), log k, k
ROW_LOG_N, ROW_LOG_K, ROW_K = 0, 1, 2


def constant_table():
    """The placeholder size table of the constant model (never read)."""
    return np.zeros((3, 1))


def size_table(n_nodes, k_nodes):
    """The (3, m) table of nodes (N particles, k): sorted by N, one node per N (the
    geometric mean of the k of equal N)."""
    n_nodes = np.asarray(n_nodes, float)
    k_nodes = np.asarray(k_nodes, float)
    if n_nodes.shape != k_nodes.shape or n_nodes.size == 0:
        raise ValueError("size table: need as many k as N, at least one")
    if not (np.all(np.isfinite(n_nodes)) and np.all(n_nodes >= 1) and np.all(np.isfinite(k_nodes))
            and np.all(k_nodes > 0)):
        raise ValueError("size table: N must be >= 1 and k finite and > 0")
    uniq = np.unique(n_nodes)
    log_k = np.array([np.mean(np.log(k_nodes[n_nodes == u])) for u in uniq])
    k = np.array([k_nodes[n_nodes == u][0] if np.sum(n_nodes == u) == 1 else math.exp(lk)
                  for u, lk in zip(uniq, log_k, strict=True)])
    return np.vstack([np.log(uniq), log_k, k])


@njit(cache=True)
def k_of_size(table, n_particles):
    """k of a cluster of n_particles: the node's k at a node, log-log linear between
    nodes, the end node's k beyond them (a cluster smaller or larger than every
    calibrated droplet takes the nearest calibrated one's k)."""
    m = table.shape[1]
    x = math.log(max(n_particles, 1))
    if x <= table[ROW_LOG_N, 0]:
        return table[ROW_K, 0]
    if x >= table[ROW_LOG_N, m - 1]:
        return table[ROW_K, m - 1]
    j = 0
    while table[ROW_LOG_N, j + 1] < x:
        j += 1
    if table[ROW_LOG_N, j + 1] == x:
        return table[ROW_K, j + 1]
    w = (x - table[ROW_LOG_N, j]) / (table[ROW_LOG_N, j + 1] - table[ROW_LOG_N, j])
    return math.exp(table[ROW_LOG_K, j] + w * (table[ROW_LOG_K, j + 1] - table[ROW_LOG_K, j]))


@njit(cache=True)
def assign_size_friction(pos, n, order, start, nbr, link, parent, size, table, num, den, fric):
    """fric[i] = num k / den with k = k_of_size(size of i's cluster), num = 4 d nu and
    den = lambda0 n0 (eq. 16); the clusters labelled afresh (parent, size: work arrays
    of mps.clusters.label_clusters)."""
    label_clusters(pos, n, order, start, nbr, link, parent, size)
    for i in range(n):
        if parent[i] == i:
            fric[i] = num * k_of_size(table, size[i]) / den
    for i in range(n):
        fric[i] = fric[parent[i]]
