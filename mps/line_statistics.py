"""What crosses the measurement line, and how one flow compares with another.

The paper (Kushiya et al., section 4) reports the mean and standard deviation
of the x-velocity of every particle crossing the line 500 mm down the slope,
over all seeds of a case. A mean alone cannot tell a train of single particles
from one of large droplets, so the line is also described by what crosses:
the size of the cluster (particles connected within re) each crossing particle
belongs to, whether it touches the wall, and how many layers its cluster has.
Two flows are compared by the Wasserstein-1 distance between their crossing
velocity distributions (the mean absolute shift needed to turn one into the
other, m/s): zero only when the distributions are equal, and equal to the
difference of the means when one is a shifted copy of the other.
"""

import numpy as np
from scipy.stats import wasserstein_distance

from .linefit import line_fit, log

CONTACT_L0 = 1.5          # a particle closer than 1.5 l0 to the wall touches it (as droplets)
SIZE_CLASSES = (1, 2, 10, 100, 1000)   # lower bounds of the cluster-size classes
SIZE_CLASS_LABELS = ("1", "2-9", "10-99", "100-999", ">=1000")


def wasserstein1(a, b):
    """Wasserstein-1 distance (m/s) between two samples of velocities; NaN if one is empty."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.size == 0 or b.size == 0:
        return float("nan")
    return float(wasserstein_distance(a, b))


def size_class_counts(cluster_size):
    """Crossings per cluster-size class (SIZE_CLASSES), as an int array."""
    s = np.asarray(cluster_size)
    edges = list(SIZE_CLASSES) + [np.iinfo(np.int64).max]
    return np.array([int(np.sum((s >= lo) & (s < hi))) for lo, hi in zip(edges[:-1], edges[1:],
                                                                         strict=True)])


def layers(cluster_top_m, l0_m):
    """Layers of a cluster from its top height: the first row sits at h = l0, so round(top / l0)."""
    return np.maximum(1, np.rint(np.asarray(cluster_top_m) / l0_m)).astype(np.int64)


def summary(vx, cluster_size, height_m, cluster_top_m, l0_m):
    """Line statistics of one case (all seeds pooled): a dict of floats.

    vx_mean / vx_std (population, as the paper's bars), n_m, fraction of
    crossings by single particles, by one-layer clusters (chains on the wall),
    by particles touching the wall, median cluster size and layers."""
    vx = np.asarray(vx, dtype=float)
    n = vx.size
    if n == 0:
        nan = float("nan")
        return {"vx_mean": nan, "vx_std": nan, "n_m": 0, "single_fraction": nan,
                "one_layer_fraction": nan, "wall_contact_fraction": nan,
                "cluster_size_median": nan, "layers_median": nan}
    lay = layers(cluster_top_m, l0_m)
    return {
        "vx_mean": float(vx.mean()),
        "vx_std": float(vx.std()),
        "n_m": int(n),
        "single_fraction": float(np.mean(np.asarray(cluster_size) == 1)),
        "one_layer_fraction": float(np.mean(lay == 1)),
        "wall_contact_fraction": float(np.mean(np.asarray(height_m) < CONTACT_L0 * l0_m)),
        "cluster_size_median": float(np.median(cluster_size)),
        "layers_median": float(np.median(lay)),
    }


def power_law_exponent(q, u):
    """Least-squares b of log u = a + b log q (u grows as q^b); NaN with fewer than 2 points."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    ok = np.isfinite(q) & np.isfinite(u) & (q > 0) & (u > 0)
    if ok.sum() < 2:
        return float("nan")
    b, _a = line_fit(log(q[ok]), log(u[ok]))
    return float(b)
