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
"""

import math
from pathlib import Path

import numpy as np

from .params import ParameterError
from .roughness import size_table
from .scenes.droplet import droplet_particle_count

# the study's archive: the map the solver uses when none is given
ARCHIVE_K_MAP = Path(__file__).resolve().parents[1] / "results" / "tables" / "k_map.nc"


def _log_axis(values, name):
    v = np.asarray(values, float)
    if v.ndim != 1 or v.size < 1 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ParameterError(f"k map: {name} must be a list of positive numbers, got {values!r}")
    if v.size > 1 and np.any(np.diff(v) <= 0):
        raise ParameterError(f"k map: {name} must increase strictly, got {v.tolist()}")
    return v


class KMap:
    """k_opt on a grid l0_mm x diameter_mm (mm). k: array (len(l0_mm), len(diameter_mm))."""

    def __init__(self, l0_mm, diameter_mm, k, source="(in memory)"):
        self.l0_mm = _log_axis(l0_mm, "l0_mm")
        self.diameter_mm = _log_axis(diameter_mm, "diameter_mm")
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
                        f"k map {self.source}: k_opt = {k!r} at l0 = {l0:g} mm, D = {d:g} mm "
                        f"(a droplet of {n} particles) must be finite and > 0")
            if not np.any(np.isfinite(self.k_opt[i])):
                raise ParameterError(f"k map {self.source}: no finite k_opt at l0 = {l0:g} mm")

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
                return cls(k.l0_mm.values, k.diameter_mm.values, k.values, source=path)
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
                                     f"[{lo:g}, {hi:g}] mm ({self.source}; extrapolate=True clamps)")
            x = min(max(x, lo), hi)
        j = int(np.searchsorted(axis, x * (1 - 1e-12)))
        j = min(max(j, 0), axis.size - 1)
        if math.isclose(axis[j], x, rel_tol=1e-9) or j == 0:
            return j, j, 0.0
        i = j - 1
        w = (math.log(x) - math.log(axis[i])) / (math.log(axis[j]) - math.log(axis[i]))
        return i, j, w

    def k(self, l0_mm, diameter_mm, extrapolate=False):
        """k_opt(l0, D) by log-log interpolation (exact at the nodes)."""
        i0, i1, wl = self._bracket(self.l0_mm, float(l0_mm), "l0", extrapolate)
        j0, j1, wd = self._bracket(self.diameter_mm, float(diameter_mm), "diameter", extrapolate)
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
                acc += w * math.log(k)
        if wl == 0.0 and wd == 0.0:
            return float(self.k_opt[i0, j0])
        return math.exp(acc)

    def nodes_at(self, l0_mm, extrapolate=False):
        """[(N particles, k)] at spacing l0: the calibrated sizes that hold a particle there,
        N = round(pi D^2 / (4 l0^2)) and k interpolated in l0 only."""
        i0, i1, wl = self._bracket(self.l0_mm, float(l0_mm), "l0", extrapolate)
        out = []
        for j, d in enumerate(self.diameter_mm):
            n = droplet_particle_count(float(l0_mm) * 1e-3, d * 1e-3)
            ks = self.k_opt[[i0, i1], j]
            if n < 1 or not np.all(np.isfinite(ks)):
                continue
            k = ks[0] if wl == 0.0 else math.exp((1 - wl) * math.log(ks[0]) + wl * math.log(ks[1]))
            out.append((n, float(k)))
        if not out:
            raise ParameterError(f"k map {self.source}: no calibrated droplet size holds a particle "
                                 f"at l0 = {l0_mm:g} mm")
        return out

    def size_table(self, l0_mm, extrapolate=False):
        """The solver's (3, m) table at l0 (mps.roughness.size_table)."""
        nodes = self.nodes_at(l0_mm, extrapolate)
        return size_table([n for n, _ in nodes], [k for _, k in nodes])


def load(path=None):
    """KMap.from_file (the archive's map when path is None)."""
    return KMap.from_file(path)
