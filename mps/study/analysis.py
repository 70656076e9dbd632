"""What the study measures on a droplet run: terminal velocity, contact angles,
the main cluster of a snapshot, and the few scalars the tables keep."""

import math

import numpy as np

from ..api import terminal_velocity  # noqa: F401  (the terminal-velocity window: mean and drift)
from ..clusters import label_clusters
from ..linefit import line_fit
from ..neighbours import build_list
from ..params import RE_L0


def main_cluster(x, y, link):
    """Indices of the largest connected group of the finite points (links shorter than
    `link`), ties to the group holding the smallest index.

    The solver's own cluster labels (mps.clusters, the droplet's main cluster of
    every sample) over its own neighbour list, so a snapshot's droplet is the one
    the time series measured."""
    pts = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
    idx = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
    n = len(idx)
    if n <= 1:
        return idx
    pos = np.ascontiguousarray(pts[idx])
    order = np.zeros(n, np.int64)
    cell_keys = np.zeros(n, np.int64)
    start = np.zeros(n + 1, np.int64)
    ref_pos = np.zeros((n, 2))
    nbr = build_list(pos, n, float(link), ref_pos, order, cell_keys, start, np.zeros(24 * n, np.int64))
    parent = np.zeros(n, np.int64)
    size = np.zeros(n, np.int64)
    root = label_clusters(pos, n, order, start, nbr, float(link), parent, size)
    return idx[parent[:n] == root]


def contact_angles(x, y, l0_m, direction=1.0, link_l0=RE_L0, fit_fraction=0.3, min_rows=2):
    """Advancing and receding contact angles (degrees, inside the liquid) from a shape.

    x, y: particle positions (m), the wall at y = 0, x down the slope. Of the main
    cluster, the particles are binned into rows of height l0; in each of the
    lowest rows (those within `fit_fraction` of the droplet's height, at least
    `min_rows`) the front-most and rear-most particle mark the outline. A line
    x = a + b y through each edge gives the angle between the wall and the
    interface: theta = acos(-b / sqrt(1 + b^2)) at the front (the liquid lies
    behind it), acos(b / sqrt(1 + b^2)) at the rear. `direction` is the sign of
    the motion (the front is the downslope edge when it is positive).
    Returns (advancing, receding, rows used); NaN where fewer than `min_rows`
    rows exist (a film one particle high has no angle to measure).
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    keep = main_cluster(x, y, link_l0 * l0_m)
    if len(keep) < 3:
        return math.nan, math.nan, 0
    x, y = x[keep], y[keep]
    rows = np.rint(y / l0_m).astype(int)
    r0 = rows.min()
    height_rows = rows.max() - r0 + 1
    n_fit = max(min_rows, int(math.ceil(fit_fraction * height_rows)))
    use = [r for r in range(r0, r0 + n_fit) if np.any(rows == r)]
    if len(use) < min_rows:
        return math.nan, math.nan, len(use)
    yy = np.array([np.mean(y[rows == r]) for r in use])
    front = np.array([np.max(x[rows == r]) for r in use])
    rear = np.array([np.min(x[rows == r]) for r in use])
    if direction < 0:
        front, rear = -rear, -front
    b_front = line_fit(yy, front)[0]
    b_rear = line_fit(yy, rear)[0]
    adv = math.degrees(math.acos(-b_front / math.sqrt(1.0 + b_front ** 2)))
    rec = math.degrees(math.acos(b_rear / math.sqrt(1.0 + b_rear ** 2)))
    return adv, rec, len(use)


def side_view(ds, l0_m, snapshot=-1):
    """(x, height) of a snapshot's particles as seen from the side: in 2D all of them
    (x, y); in 3D (docs/design.md §5) the slice through the main cluster's middle
    across the slope, |y - y_mid| < l0 / 2 (one lattice row), with z as the height,
    so that contact_angles measures the angles in the plane of the motion."""
    x = ds.snapshot_x.values[snapshot]
    if "snapshot_z" not in ds:
        return x, ds.snapshot_y.values[snapshot]
    y, z = ds.snapshot_y.values[snapshot], ds.snapshot_z.values[snapshot]
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(z)
    if not ok.any():
        return x[:0], z[:0]
    y_mid = float(np.median(y[ok]))
    keep = ok & (np.abs(y - y_mid) < 0.5 * l0_m)
    return x[keep], z[keep]


def drop_snapshots(ds):
    names = [v for v in ds.data_vars if v.startswith("snapshot_")]
    return ds.drop_vars(names + [c for c in ("snapshot_time",) if c in ds.coords])


def terminal_scalars(ds):
    """The few numbers of a droplet run the tables keep."""
    return {
        "terminal_velocity": float(ds.terminal_velocity),
        "terminal_drift": float(ds.terminal_drift),
        "contact_fraction": float(ds.contact_fraction_terminal),
        "n_detached_max": int(ds.n_detached_max),
        "wall_time_s": float(ds.wall_time_s),
        "status": str(ds.attrs.get("status", "unknown")),
    }
