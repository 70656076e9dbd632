"""Fits of the optimal k against l0 (paper Fig. 3, 5): Mode F and Mode C.

Least squares of log10 k against log10 l0, separately for the paper's two
groups (the `n_f` smallest l0: Mode F; the rest: Mode C), each with slope,
intercept, R^2 and the residual scatter; a data-driven split (the breakpoint
with the least total squared error of the two fits); and the eq. 18-19 theory
coefficient k / l0^2 from the solver's own constants.
"""

import json
import math

import numpy as np
import xarray as xr

from .. import params as P
from ..linefit import line_fit, log10
from ..variables import finish_dataset


def fit_loglog(l0, k):
    """Least squares log10 k = intercept + slope log10 l0.

    Returns dict: slope, intercept, prefactor (10^intercept: k = prefactor l0^slope),
    r_squared, residual_std (std of the log10 residuals, ddof = 0), sse, n.
    R^2 is NaN for fewer than two points or a constant log k (no variance to explain)."""
    x = log10(l0)
    y = log10(k)
    n = len(x)
    out = {"slope": math.nan, "intercept": math.nan, "prefactor": math.nan, "r_squared": math.nan,
           "residual_std": math.nan, "sse": math.nan, "n": n}
    if n < 2 or np.ptp(x) == 0:
        if n == 1:
            out.update(sse=0.0, residual_std=0.0)
        return out
    slope, intercept = line_fit(x, y)
    res = y - (intercept + slope * x)
    sse = float(np.sum(res ** 2))
    sst = float(np.sum((y - y.mean()) ** 2))
    out.update(slope=float(slope), intercept=float(intercept), prefactor=float(10 ** intercept),
               r_squared=(1.0 - sse / sst) if sst > 0 else math.nan,
               residual_std=float(np.sqrt(sse / n)), sse=sse)
    return out


def best_breakpoint(l0, k, min_size=2):
    """The split of the l0-sorted points into (smaller, larger) groups with the
    least total squared error of the two log-log fits.

    Returns (n_small, total_sse, [(n_small, sse) for every split tried])."""
    order = np.argsort(l0)
    l0 = np.asarray(l0, float)[order]
    k = np.asarray(k, float)[order]
    n = len(l0)
    tried = []
    for m in range(min_size, n - min_size + 1):
        sse = fit_loglog(l0[:m], k[:m])["sse"] + fit_loglog(l0[m:], k[m:])["sse"]
        tried.append((m, float(sse)))
    if not tried:
        return -1, math.nan, []
    m, sse = min(tried, key=lambda t: (t[1], t[0]))
    return m, sse, tried


def theory_coefficient(target_velocity_m_s=P.U_F_REFERENCE_M_S, angle_deg=P.ALPHA_REFERENCE_DEG, dim=2):
    """eq. 18: k / l0^2 (l0 in mm) from mps.api.constants, in 2D or (dim 3) with the
    cubic lattice's constants and d = 3."""
    from ..api import constants
    return float(constants(1.0, u_f_m_s=target_velocity_m_s, angle_deg=angle_deg,
                           dim=dim)["mode_c_coefficient"])


def mode_fits(l0, k, n_f=4, min_size=2):
    """Both fits and the data-driven split, as plain dicts.

    Points with a non-finite or non-positive k are left out (and listed)."""
    l0 = np.asarray(l0, float)
    k = np.asarray(k, float)
    order = np.argsort(l0)
    l0, k = l0[order], k[order]
    ok = np.isfinite(k) & (k > 0) & np.isfinite(l0) & (l0 > 0)
    groups = {"F": np.arange(len(l0)) < n_f, "C": np.arange(len(l0)) >= n_f}
    fits = {}
    for name, sel in groups.items():
        use = sel & ok
        f = fit_loglog(l0[use], k[use])
        f["members"] = [float(v) for v in l0[use]]
        f["excluded"] = [float(v) for v in l0[sel & ~ok]]
        fits[name] = f
    m, sse, tried = best_breakpoint(l0[ok], k[ok], min_size)
    paper_split = int(np.sum(groups["F"] & ok))
    split = {"n_small": m, "sse": sse, "tried": tried,
             "l0_boundary": (float(np.sqrt(l0[ok][m - 1] * l0[ok][m])) if 0 < m < ok.sum() else math.nan),
             "paper_n_small": paper_split,
             "paper_sse": fits["F"]["sse"] + fits["C"]["sse"],
             "agrees_with_paper": bool(m == paper_split)}
    return fits, split


def mode_fits_table(optimal_k, n_f=None, target_velocity_m_s=None, angle_deg=P.ALPHA_REFERENCE_DEG,
                    config=None):
    """The mode_fits table from an optimal_k table (dims mode = F, C)."""
    if n_f is None:
        n_f = int(optimal_k.attrs.get("mode_f_count", 4))
    if target_velocity_m_s is None:
        target_velocity_m_s = float(optimal_k.attrs.get("target_velocity_m_s", P.U_F_REFERENCE_M_S))
    l0 = optimal_k.l0_mm.values
    k = optimal_k.k_opt.values
    fits, split = mode_fits(l0, k, n_f)
    modes = ["F", "C"]
    ds = xr.Dataset(coords={"mode": ("mode", np.array(modes))})
    for name in ("slope", "intercept", "prefactor", "r_squared", "residual_std", "n"):
        ds[name] = ("mode", np.array([fits[m][name] for m in modes]))
    ds["n"] = ds["n"].astype(int)
    # two points fix a line: its R^2 is 1 and its residuals 0 whatever k does, so say so
    few = [f"Mode {m}: {fits[m]['n']} point{'s' if fits[m]['n'] != 1 else ''}" for m in modes
           if fits[m]["n"] <= 2]
    if few:
        ds["r_squared"].attrs["note"] = ("; ".join(few) + ": a line through two points or fewer, "
                                         "its R^2 (1 or NaN) says nothing of the fit")
    for name in ("members", "excluded"):
        ds[name] = ("mode", np.array([",".join(f"{v:.3f}" for v in fits[m][name]) for m in modes]))
    dim = int(optimal_k.attrs.get("dim", 2))
    coef = theory_coefficient(target_velocity_m_s, angle_deg, dim)
    # the paper's 13.63 is the 2D value; in 3D there is no paper value to set beside it
    ds["theory_coefficient"] = ((), coef, {**({"paper_value": 13.63} if dim == 2 else {"dim": dim}),
                                           "target_velocity_m_s": float(target_velocity_m_s),
                                           "angle_deg": angle_deg})
    c_members = np.array(fits["C"]["members"])
    ratio = np.array([math.nan])
    if len(c_members):
        kc = optimal_k.k_opt.sel(l0_mm=c_members).values
        ratio = kc / (coef * c_members ** 2)
    ds["theory_ratio_mean"] = ((), float(np.mean(ratio)))
    ds["theory_log_rms"] = ((), float(np.sqrt(np.mean(log10(ratio) ** 2))))
    ds["split_n_small"] = ((), int(split["n_small"]))
    ds["split_l0_boundary"] = ((), split["l0_boundary"])
    ds["split_sse"] = ((), split["sse"])
    ds["paper_split_sse"] = ((), split["paper_sse"])
    ds["split_agrees_with_paper"] = ((), int(split["agrees_with_paper"]))
    ds["split_candidates_n_small"] = ("split", np.array([t[0] for t in split["tried"]], int))
    ds["split_candidates_sse"] = ("split", np.array([t[1] for t in split["tried"]]))
    if "mode_by_contact" in optimal_k:
        by_contact = optimal_k.mode_by_contact.values.astype(str)
        ds["contact_split_n_small"] = ((), int(np.sum(by_contact == "F")))
        ds["contact_split_agrees_with_paper"] = ((), int(
            list(by_contact) == ["F"] * n_f + ["C"] * (len(by_contact) - n_f)))
    ds.attrs["mode_f_count"] = int(n_f)
    if dim != 2:
        ds.attrs["dim"] = dim
    ds.attrs["fits"] = json.dumps({m: {k: v for k, v in fits[m].items()} for m in modes})
    return finish_dataset(ds, "log-log fits of k_opt against l0: Mode F and Mode C", config,
                          context="mode_fits")
