"""2D beside 3D: the optimal k and its modes of the paper's 2D study and of the same
study in 3D (config/config3d.yaml, docs/design.md §5.3), in one table.

Both come from their own finished tables (optimal_k.nc, mode_fits.nc); nothing is
re-run. Rows are the l0 either study searched (NaN where one did not); per
dimension the eq. 18 coefficient from that dimension's own constants, the
ratio of each k_opt to it (Mode C follows its eq. 18 where the ratio is 1) and
the two fits.
"""

import numpy as np
import xarray as xr

from ..variables import finish_dataset

DIMS = (2, 3)
PER_L0 = ("k_opt", "k_opt_std", "velocity_at_k_opt", "contact_fraction", "n_particles", "k_theory")
PER_L0_STR = ("mode_by_contact", "search_status")
FIT_VARS = ("slope", "prefactor", "r_squared", "residual_std", "n")


def _dim(ds):
    return int(ds.attrs.get("dim", 2))


def dims_compare_table(opt_2d, fits_2d, opt_3d, fits_3d, config=None):
    """dims (dim, l0_mm) and (dim, mode): the two studies side by side."""
    pairs = {2: (opt_2d, fits_2d), 3: (opt_3d, fits_3d)}
    for want, (opt, fits) in pairs.items():
        if _dim(opt) != want or _dim(fits) != want:
            raise ValueError(f"dims_compare: the {want}D tables say dim = {_dim(opt)} / {_dim(fits)}")
    l0 = np.array(sorted({round(float(v), 6) for o, _f in pairs.values() for v in o.l0_mm.values}))
    out = xr.Dataset(coords={"dim": ("dim", np.array(DIMS)), "l0_mm": ("l0_mm", l0),
                             "mode": ("mode", np.array(["F", "C"]))})
    for name in PER_L0 + PER_L0_STR:
        is_str = name in PER_L0_STR
        grid = np.full((len(DIMS), len(l0)), "" if is_str else np.nan, dtype=object if is_str else float)
        for i, d in enumerate(DIMS):
            opt = pairs[d][0]
            for x, v in zip(opt.l0_mm.values, opt[name].values, strict=True):
                grid[i, int(np.argmin(np.abs(l0 - x)))] = str(v) if is_str else float(v)
        out[name] = (("dim", "l0_mm"), grid.astype(str) if is_str else grid)
    coef = np.array([float(pairs[d][1].theory_coefficient) for d in DIMS])
    out["theory_coefficient"] = ("dim", coef)
    out["theory_ratio"] = (("dim", "l0_mm"), out.k_opt.values / (coef[:, None] * l0[None, :] ** 2),
                           {"comment": "k_opt / (eq. 18 coefficient l0^2): 1 where Mode C follows eq. 18"})
    for name in FIT_VARS:
        out[f"fit_{name}"] = (("dim", "mode"), np.array([[float(pairs[d][1][name].sel(mode=m))
                                                           for m in ("F", "C")] for d in DIMS]))
    out["split_l0_boundary"] = ("dim", np.array([float(pairs[d][1].split_l0_boundary) for d in DIMS]))
    out["split_n_small"] = ("dim", np.array([int(pairs[d][1].split_n_small) for d in DIMS]))
    out.attrs["target_velocity_m_s_2d"] = float(opt_2d.attrs["target_velocity_m_s"])
    out.attrs["target_velocity_m_s_3d"] = float(opt_3d.attrs["target_velocity_m_s"])
    return finish_dataset(out, "optimal k in 2D beside 3D", config, [opt_2d, fits_2d, opt_3d, fits_3d],
                          context="dims_compare")
