"""Connected clusters of particles: the droplet is its main cluster.

Two particles are connected when they are closer than re (3.1 l0), the reach
of every force between them: a particle farther than that from all others
feels nothing of the droplet, so it has detached. Union-find over the
half neighbour list (each pair once); every root is the smallest index of its cluster
whatever the order of the unions (the larger root always goes under the smaller), so the
labels are deterministic; the main cluster is the largest, ties going to the one with
the smallest particle index.
"""

from numba import njit


@njit(cache=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True)
def _link(parent, ri, rj):
    """Join two trees by their roots, the larger root under the smaller (deterministic).

    Returns the root of the joined tree."""
    if ri < rj:
        parent[rj] = ri
        return ri
    if rj < ri:
        parent[ri] = rj
        return rj
    return ri


@njit(cache=True)
def _join(parent, ri, j):
    """The root of ri's tree (ri a root) joined with j's. A j right under ri already (most
    pairs of a body once its first rows are joined) costs one load: no find, no store, and
    the same trees' roots (each the smallest particle of its tree) whatever is skipped."""
    if parent[j] == ri:
        return ri
    return _link(parent, ri, _find(parent, j))


@njit(cache=True)
def label_clusters(pos, n, order, start, nbr, link, parent, size):
    """parent[i] becomes the root of i's cluster. Returns the main root (-1 if n == 0)."""
    link2 = link * link
    three = pos.shape[1] == 3  # positions (n, 2) or (n, 3)
    for i in range(n):
        parent[i] = i
    for s in range(n):
        i = order[s]
        ri = _find(parent, i)  # i's root, kept current through the row's unions
        xi = pos[i, 0]
        yi = pos[i, 1]
        for a in range(start[s], start[s + 1]):
            j = nbr[a]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            r2 = dx * dx + dy * dy
            if three:
                dz = pos[j, 2] - pos[i, 2]
                r2 += dz * dz
            if r2 < link2:
                ri = _join(parent, ri, j)
    for i in range(n):
        size[i] = 0
    for i in range(n):
        r = _find(parent, i)
        parent[i] = r
        size[r] += 1
    best = -1
    best_size = 0
    for i in range(n):
        if size[i] > best_size:
            best_size = size[i]
            best = i
    return best
