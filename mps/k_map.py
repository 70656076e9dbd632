"""The calibration map k_opt(l0, D) of the size-aware roughness, read and interpolated.

The map (table k_map.nc of the study, `snakemake size_k`) holds, for every particle
spacing l0 and droplet diameter D it calibrated, the k with which a droplet of
diameter D at spacing l0 slides at the reference resolution's speed u_ref(D)
(docs/design.md "A size-aware k"). Entries where a droplet of D holds no particle
at l0 (round(pi D^2 / (4 l0^2)) = 0) are NaN by construction; every other entry
must be finite and positive.

Interpolation is linear in (log l0, log D) -> log k: exact at the nodes, monotone
between two nodes. Outside the calibrated ranges `k` raises ParameterError unless
extrapolate=True (then the nearest node's value: clamped, never extrapolated).
`size_table(l0)` gives the solver's per-run table of (N particles, k) nodes
(mps.roughness).

A map may also carry the reference velocity curve u_ref(D) (`u_ref_curve` on
`curve_diameter_mm`, every calibrated D among its sizes), the k of a lone particle per
l0 (`k_single`, eq. 18 with u_ref at the particle's own equivalent diameter sqrt(4/pi)
l0) and which calibrated droplets slide in Mode C (`mode_c`). Then, between two sizes
that both slide in Mode C, the map interpolates C = k u_ref (log-log) and divides by
u_ref of the size itself, k = C / u_ref(D): a Mode C droplet is a chain on the wall, whose
terminal velocity is u ~ 1/k with a mobility C that does not depend on its size (exact
for a lone particle, eq. 18; over the map's own regular searches d ln u / d ln k = -0.76
to -1.0). Next to a Mode F droplet it interpolates k itself: Mode F's k hardly depends on
the size (the paper's finding for one size; at l0 = 0.3 mm here 15.3-15.8 from 4.8 to
9.6 mm). u_ref(D) between the curve's sizes is a monotone cubic in (log D, log u)
(docs/design.md "A size-aware k"). At the nodes the map is exact; without a curve it
interpolates k everywhere, as the first map did.
"""

import math
from pathlib import Path

import numpy as np

from .params import ParameterError
from .roughness import size_table
from .scenes.droplet import droplet_particle_count

# the solver's nodes along a u_ref curve: every N up to FINE_GRID_ALL_N, then
# FINE_GRID_LOG_N log-spaced N up to the curve's largest droplet (between two nodes k is
# log-log linear in N, mps.roughness.k_of_size)
FINE_GRID_ALL_N = 32
FINE_GRID_LOG_N = 48

# the study's archive: the map the solver uses when none is given
ARCHIVE_K_MAP = Path(__file__).resolve().parents[1] / "results" / "tables" / "k_map.nc"


def _log_axis(values, name, source="(in memory)"):
    v = np.asarray(values, float)
    if v.ndim != 1 or v.size < 1 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ParameterError(f"k map {source}: {name} must be a list of positive numbers, got {values!r}")
    if v.size > 1 and np.any(np.diff(v) <= 0):
        raise ParameterError(f"k map {source}: {name} must increase strictly, got {v.tolist()}")
    return v


def fine_grid(n_top):
    """The solver's N nodes up to n_top: every N up to FINE_GRID_ALL_N, then
    FINE_GRID_LOG_N log-spaced N (rounded, unique, ascending)."""
    grid = np.unique(np.concatenate([np.arange(1, min(n_top, FINE_GRID_ALL_N) + 1),
                                     np.round(np.geomspace(FINE_GRID_ALL_N, max(n_top, FINE_GRID_ALL_N),
                                                           FINE_GRID_LOG_N))]))
    return grid[(grid >= 1) & (grid <= n_top)]


def u_ref_interpolant(diameters_mm, u_ref_m_s):
    """u_ref(D) through the points (D ascending): a monotone cubic (PCHIP) in (log D, log u),
    which follows the curve's bends without overshoot (a straight log-log line between two
    sizes cuts under a concave stretch); the end value beyond the ends."""
    d = np.asarray(diameters_mm, float)
    u = np.asarray(u_ref_m_s, float)
    if d.size < 2:
        return lambda x: float(u[0])
    from scipy.interpolate import PchipInterpolator
    cubic = PchipInterpolator(np.log(d), np.log(u), extrapolate=False)

    def u_of(x):
        x = float(x)
        if x <= d[0]:
            return float(u[0])
        if x >= d[-1]:
            return float(u[-1])
        return float(np.exp(cubic(math.log(x))))
    return u_of


class KMap:
    """k_opt on a grid l0_mm x diameter_mm (mm). k: array (len(l0_mm), len(diameter_mm))."""

    def __init__(self, l0_mm, diameter_mm, k, source="(in memory)", curve=None, k_single=None,
                 mode_c=None):
        """curve: optional (diameters_mm, u_ref_m_s), the reference velocity curve;
        k_single: optional k of a lone particle per l0 (NaN where none); mode_c: optional
        (l0, D) booleans, the calibrated droplet in Mode C (default: every node)."""
        self.l0_mm = _log_axis(l0_mm, "l0_mm", source)
        self.diameter_mm = _log_axis(diameter_mm, "diameter_mm", source)
        self.k_opt = np.asarray(k, float)
        self.source = str(source)
        if self.k_opt.shape != (self.l0_mm.size, self.diameter_mm.size):
            raise ParameterError(f"k map {self.source}: k_opt has shape {self.k_opt.shape}, expected "
                                 f"({self.l0_mm.size}, {self.diameter_mm.size}) (l0_mm, diameter_mm)")
        for i, l0 in enumerate(self.l0_mm):
            for j, d in enumerate(self.diameter_mm):
                n = droplet_particle_count(l0 * 1e-3, d * 1e-3)
                k = self.k_opt[i, j]
                if n >= 1 and not (np.isfinite(k) and k > 0):
                    raise ParameterError(
                        f"k map {self.source}: k_opt = {float(k)!r} at l0 = {l0:g} mm, D = {d:g} mm "
                        f"(a droplet of {n} particles) must be finite and > 0")
            if not np.any(np.isfinite(self.k_opt[i])):
                raise ParameterError(f"k map {self.source}: no finite k_opt at l0 = {l0:g} mm")
        self.curve_d_mm = self.curve_u = self.k_single = self._curve = None
        self.mode_c = (np.ones(self.k_opt.shape, bool) if mode_c is None
                       else np.asarray(mode_c, bool).reshape(self.k_opt.shape))
        if curve is not None:
            self._set_curve(*curve, k_single)

    def _set_curve(self, curve_d_mm, curve_u_m_s, k_single):
        d = _log_axis(curve_d_mm, "curve_diameter_mm", self.source)
        u = np.asarray(curve_u_m_s, float)
        if u.shape != d.shape or not (np.all(np.isfinite(u)) and np.all(u > 0)):
            raise ParameterError(f"k map {self.source}: u_ref_curve must be finite and > 0 at every "
                                 f"curve_diameter_mm, got {u.tolist()}")
        missing = [float(x) for x in self.diameter_mm
                   if not np.any(np.isclose(d, x, rtol=1e-9, atol=0.0))]
        if missing:
            raise ParameterError(f"k map {self.source}: the u_ref curve lacks the calibrated "
                                 f"diameters {missing} mm")
        ks = np.full(self.l0_mm.size, np.nan) if k_single is None else np.asarray(k_single, float)
        if ks.shape != self.l0_mm.shape or np.any(ks[np.isfinite(ks)] <= 0):
            raise ParameterError(f"k map {self.source}: k_single must be one k > 0 (or NaN) per l0")
        self.curve_d_mm, self.curve_u, self.k_single = d, u, ks
        self._curve = u_ref_interpolant(d, u)

    @classmethod
    def from_file(cls, path=None):
        """The map of a k_map.nc (default: the archive's results/tables/k_map.nc)."""
        import xarray as xr
        path = Path(path) if path is not None else ARCHIVE_K_MAP
        if not path.exists():
            raise ParameterError(f"k map {path} is missing (run `snakemake size_k`, or pass --k-map FILE)")
        try:
            with xr.open_dataset(path) as ds:
                if "k_opt" not in ds or set(ds.k_opt.dims) != {"l0_mm", "diameter_mm"}:
                    raise ParameterError(f"k map {path}: no variable k_opt(l0_mm, diameter_mm)")
                k = ds.k_opt.transpose("l0_mm", "diameter_mm")
                if k.dtype.kind not in "iuf":
                    raise ParameterError(f"k map {path}: k_opt holds {k.dtype} values, not numbers")
                # each optional variable on the dims the lookup reads it on, or a one-line error
                for name, dims in (("k_single", {"l0_mm"}), ("mode_c", {"l0_mm", "diameter_mm"}),
                                   ("u_ref_curve", {"curve_diameter_mm"})):
                    if name in ds and set(ds[name].dims) != dims:
                        raise ParameterError(f"k map {path}: {name} must be on {' x '.join(sorted(dims))}, "
                                             f"not on {', '.join(ds[name].dims) or 'no dimension'}")
                curve = k_single = None
                if "u_ref_curve" in ds:
                    curve = (ds.curve_diameter_mm.values, ds.u_ref_curve.values)
                    if "k_single" in ds:
                        k_single = ds.k_single.sel(l0_mm=k.l0_mm).values
                mode_c = (ds.mode_c.transpose("l0_mm", "diameter_mm").values.astype(bool)
                          if "mode_c" in ds else None)
                return cls(k.l0_mm.values, k.diameter_mm.values, k.values, source=path,
                           curve=curve, k_single=k_single, mode_c=mode_c)
        except (OSError, ValueError) as exc:
            if isinstance(exc, ParameterError):
                raise
            raise ParameterError(f"k map {path} cannot be read as netCDF: {exc}") from exc

    # ------------------------------------------------------------------ lookups

    def _bracket(self, axis, x, name, extrapolate):
        """(i, j, w): x between axis[i] and axis[j] with weight w on j, in log space."""
        lo, hi = axis[0], axis[-1]
        if not (np.isfinite(x) and x > 0):
            raise ParameterError(f"{name} = {x!r} mm must be finite and > 0")
        if x < lo * (1 - 1e-9) or x > hi * (1 + 1e-9):
            if not extrapolate:
                raise ParameterError(f"{name} = {x:g} mm is outside the k map's range "
                                     f"[{lo:g}, {hi:g}] mm ({self.source}; k_map_extrapolate=True, "
                                     "or --k-map-extrapolate, clamps to it)")
            x = min(max(x, lo), hi)
        j = int(np.searchsorted(axis, x * (1 - 1e-12)))
        j = min(max(j, 0), axis.size - 1)
        if math.isclose(axis[j], x, rel_tol=1e-9) or j == 0:
            return j, j, 0.0
        i = j - 1
        w = (math.log(x) - math.log(axis[i])) / (math.log(axis[j]) - math.log(axis[i]))
        return i, j, w

    def u_ref(self, diameter_mm):
        """u_ref(D) on the map's curve (u_ref_interpolant; None without a curve)."""
        if self.curve_u is None:
            return None
        return self._curve(diameter_mm)

    def _node_u(self, j):
        """u_ref of calibrated size j (its target)."""
        return self.u_ref(self.diameter_mm[j])

    def k(self, l0_mm, diameter_mm, extrapolate=False):
        """k_opt(l0, D): exact at the nodes; between them log-log in k, or, with a u_ref
        curve, log-log in C = k u_ref and divided by u_ref(D)."""
        i0, i1, wl = self._bracket(self.l0_mm, float(l0_mm), "l0", extrapolate)
        j0, j1, wd = self._bracket(self.diameter_mm, float(diameter_mm), "diameter", extrapolate)
        if wl == 0.0 and wd == 0.0:
            return float(self.k_opt[i0, j0])
        along_curve = self.curve_u is not None and all(
            self.mode_c[i, j] for i, wi in ((i0, 1 - wl), (i1, wl)) for j, wj in ((j0, 1 - wd), (j1, wd))
            if wi * wj > 0.0)
        acc = 0.0
        for i, wi in ((i0, 1 - wl), (i1, wl)):
            for j, wj in ((j0, 1 - wd), (j1, wd)):
                w = wi * wj
                if w == 0.0:
                    continue
                k = self.k_opt[i, j]
                if not np.isfinite(k):
                    raise ParameterError(
                        f"k map {self.source}: no k at l0 = {self.l0_mm[i]:g} mm, D = "
                        f"{self.diameter_mm[j]:g} mm (no particle there) to interpolate from")
                acc += w * (math.log(k * self._node_u(j)) if along_curve else math.log(k))
        if along_curve:
            d = min(max(float(diameter_mm), self.diameter_mm[0]), self.diameter_mm[-1])
            return math.exp(acc) / self.u_ref(d)
        return math.exp(acc)

    def _in_l0(self, values, i0, i1, wl):
        """A per-l0 value interpolated log-log in l0 (NaN if either side is)."""
        a, b = values[i0], values[i1]
        if wl == 0.0:
            return float(a)
        if not (np.isfinite(a) and np.isfinite(b)):
            return math.nan
        return math.exp((1 - wl) * math.log(a) + wl * math.log(b))

    def calibrated_nodes(self, l0_mm, extrapolate=False):
        """[(N particles, k, j, Mode C)] at spacing l0: the calibrated sizes j that hold a
        particle there, N = round(pi D^2 / (4 l0^2)), k interpolated in l0 only, and whether
        the droplet is in Mode C on both map rows."""
        i0, i1, wl = self._bracket(self.l0_mm, float(l0_mm), "l0", extrapolate)
        out = []
        for j, d in enumerate(self.diameter_mm):
            n = droplet_particle_count(float(l0_mm) * 1e-3, d * 1e-3)
            k = self._in_l0(self.k_opt[:, j], i0, i1, wl)
            if n < 1 or not np.isfinite(k):
                continue
            out.append((n, k, j, bool(self.mode_c[i0, j] and self.mode_c[i1, j])))
        if not out:
            raise ParameterError(f"k map {self.source}: no calibrated droplet size holds a particle "
                                 f"at l0 = {l0_mm:g} mm")
        return out

    def nodes_at(self, l0_mm, extrapolate=False):
        """[(N particles, k)]: the solver's nodes at spacing l0.

        Without a u_ref curve: the calibrated sizes (calibrated_nodes). With one, on a fine
        grid of N up to the curve's largest droplet, at and between nodes that slide in
        Mode C (and beyond the largest, if it does): C = k u_ref interpolated log-log in N,
        k = C / u_ref(D_eq(N)), D_eq(N) = sqrt(4 N / pi) l0 the cluster's equivalent
        diameter (at a Mode C node too: its lattice droplet's volume, not the calibrated D,
        says which u_ref it must reach); a Mode F node has its calibrated k, and next to one
        k itself is interpolated, log-log in N (Mode F's k hardly depends on the size). A
        lone particle (k_single, eq. 18, Mode C) is a node at every l0 but the reference's.
        Where every calibrated size has the same k (the reference resolution) that k is
        every size's."""
        cal = self.calibrated_nodes(l0_mm, extrapolate)
        if self.curve_u is None:
            return [(n, k) for n, k, _, _ in cal]
        ks = [c[1] for c in cal]
        if max(ks) - min(ks) <= 1e-12 * max(ks):
            return [(1, ks[0])]
        l0 = float(l0_mm)
        d_eq = lambda n: math.sqrt(4.0 * n / math.pi) * l0   # noqa: E731
        by_n = {}
        for n, k, j, c in cal:
            log_c = math.log(k * self._node_u(j))
            # a Mode C node is a chain of N particles, a droplet of D_eq(N) whatever size it was
            # calibrated as (at coarse l0, D = 3 and 3.4 mm are both N = 2 at 2.127 mm): its
            # calibrated mobility C over u_ref(D_eq(N)), as for the lone particle
            log_k = log_c - math.log(self.u_ref(d_eq(n))) if c else math.log(k)
            by_n.setdefault(n, []).append((log_k, log_c, c))
        i0, i1, wl = self._bracket(self.l0_mm, l0, "l0", extrapolate)
        k1 = self._in_l0(self.k_single, i0, i1, wl)
        if np.isfinite(k1):       # a lone particle: eq. 18 exactly (replaces a calibrated N = 1)
            u1 = self.u_ref(d_eq(1))
            by_n[1] = [(math.log(k1), math.log(k1 * u1), True)]
        n_nodes = np.array(sorted(by_n), float)
        log_k = np.array([np.mean([e[0] for e in by_n[int(n)]]) for n in n_nodes])
        log_c = np.array([np.mean([e[1] for e in by_n[int(n)]]) for n in n_nodes])
        mode_c = np.array([all(e[2] for e in by_n[int(n)]) for n in n_nodes])
        n_top = max(n_nodes[-1], math.ceil(math.pi * self.curve_d_mm[-1] ** 2 / (4 * l0 ** 2)))
        grid = np.unique(np.concatenate([fine_grid(n_top), n_nodes]))
        out = []
        for n in grid:
            b = int(np.searchsorted(n_nodes, n))            # n_nodes[b - 1] < n <= n_nodes[b]
            if b < n_nodes.size and n_nodes[b] == n:
                out.append((int(n), math.exp(log_k[b])))     # a node: its own k
                continue
            a = b - 1
            if b == 0 or b == n_nodes.size:                  # beyond the smallest or largest node
                e = 0 if b == 0 else a
                k = (math.exp(log_c[e]) / self.u_ref(d_eq(n)) if mode_c[e] else math.exp(log_k[e]))
            else:
                w = (math.log(n) - math.log(n_nodes[a])) / (math.log(n_nodes[b]) - math.log(n_nodes[a]))
                if mode_c[a] and mode_c[b]:
                    k = math.exp((1 - w) * log_c[a] + w * log_c[b]) / self.u_ref(d_eq(n))
                else:
                    k = math.exp((1 - w) * log_k[a] + w * log_k[b])
            out.append((int(n), k))
        return out

    def size_table(self, l0_mm, extrapolate=False):
        """The solver's (3, m) table at l0 (mps.roughness.size_table)."""
        nodes = self.nodes_at(l0_mm, extrapolate)
        return size_table([n for n, _ in nodes], [k for _, k in nodes])


def load(path=None):
    """KMap.from_file (the archive's map when path is None)."""
    return KMap.from_file(path)
