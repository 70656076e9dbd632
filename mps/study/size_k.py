"""The size-aware k (docs/design.md "A size-aware k"): u_ref(D), the map k_opt(l0, D),
and the checks of the map on sizes it did not calibrate.

1. `size_reference`: droplets of every diameter D at the reference resolution (l0 =
   0.2 mm) with the reference k, from the exact start (seed 0) and perturbed starts;
   u_ref(D) is the mean over the starts, its scatter their standard deviation.
2. `k_map`: per (l0, D) the k that makes a droplet of D at l0 slide at u_ref(D):
   at the reference l0 the reference k (by definition); where the droplet is one
   particle, eq. 18 with u_ref(D); where it holds none, NaN; otherwise the optimal-k
   search of mps.study.search with u_ref(D) as its target.
3. `size_check`: held-out diameters at every l0, with the size model and with the
   constant k of the l0 (the 4.8 mm droplet's optimal k), against their own u_ref(D).
"""

import math
import warnings

import numpy as np
import xarray as xr

from ..k_map import u_ref_interpolant
from ..linefit import line_fit, log
from ..scenes.droplet import droplet_particle_count, lattice_volume_ratio
from ..variables import finish_dataset
from .analysis import terminal_scalars
from .cases import DropletCase, SearchCase, l0_str, run_kwargs, search_settings
from .fits import theory_coefficient
from .search import closest_mean_k


def section(config):
    return config["size_k"]


def start_perturbation(config, seed):
    """The start's displacement (in l0) of a reference or held-out start: seed 0 is the
    exact layout, every other seed displaced by up to size_k.perturb_l0 l0."""
    return 0.0 if int(seed) == 0 else float(section(config)["perturb_l0"])


def reference_case(config, diameter_mm, seed, k_ref):
    """One start of the reference droplet of diameter D (seed 0: exact; others perturbed)."""
    ref = config["reference"]
    return DropletCase(float(ref["l0_mm"]), float(k_ref), float(ref["angle_deg"]),
                       perturb_l0=start_perturbation(config, seed), seed=int(seed), label="size_reference",
                       diameter_mm=float(diameter_mm), **run_kwargs(config))


def u_ref(datasets):
    """(mean, std, n ok) of the terminal velocities of one size's reference starts."""
    u = np.array([float(d.terminal_velocity) for d in datasets if d.attrs.get("status") == "ok"])
    u = u[np.isfinite(u)]
    if u.size == 0:
        return math.nan, math.nan, 0
    return float(u.mean()), float(u.std()), int(u.size)


def size_search_case(config, l0_mm, diameter_mm, target_m_s):
    return SearchCase(float(l0_mm), float(target_m_s), float(config["optimal_k"]["angle_deg"]),
                      settings=search_settings(config), diameter_mm=float(diameter_mm),
                      **run_kwargs(config))


def map_method(config, l0_mm, diameter_mm):
    """How k_opt(l0, D) is found: reference, single_particle (eq. 18), no_particle or search."""
    if l0_str(l0_mm) == l0_str(config["reference"]["l0_mm"]):
        return "reference"
    n = droplet_particle_count(float(l0_mm) * 1e-3, float(diameter_mm) * 1e-3)
    return "no_particle" if n == 0 else "single_particle" if n == 1 else "search"


def single_particle_k(l0_mm, target_m_s, angle_deg):
    """eq. 18: the k with which a lone particle at l0 slides at target_m_s."""
    return theory_coefficient(target_m_s, angle_deg) * float(l0_mm) ** 2


# ------------------------------------------------------------------ tables

def size_reference_table(runs, held_out_mm, curve_only_mm=()):
    """Dims (diameter_mm, seed): every start; per diameter u_ref, its scatter, held_out."""
    diams = sorted({round(float(d.attrs["diameter_mm"]), 3) for d in runs})
    seeds = sorted({int(d.attrs["seed"]) for d in runs})
    shape = (len(diams), len(seeds))
    u, c, drift, wall = (np.full(shape, np.nan) for _ in range(4))
    n = np.zeros(len(diams), np.int64)
    for d in runs:
        i, j = diams.index(round(float(d.attrs["diameter_mm"]), 3)), seeds.index(int(d.attrs["seed"]))
        sc = terminal_scalars(d)
        u[i, j], c[i, j], drift[i, j], wall[i, j] = (sc["terminal_velocity"], sc["contact_fraction"],
                                                     sc["terminal_drift"], sc["wall_time_s"])
        n[i] = int(d.n_particles)
    ds = xr.Dataset(coords={"diameter_mm": ("diameter_mm", diams), "seed": ("seed", seeds)})
    ds["start_velocity"] = (("diameter_mm", "seed"), u)
    ds["start_contact_fraction"] = (("diameter_mm", "seed"), c)
    ds["start_drift"] = (("diameter_mm", "seed"), drift)
    ds["start_wall_time_s"] = (("diameter_mm", "seed"), wall)
    ds["u_ref"] = ("diameter_mm", np.nanmean(u, axis=1))
    ds["u_ref_std"] = ("diameter_mm", np.nanstd(u, axis=1))
    ds["u_ref_exact"] = ("diameter_mm", u[:, seeds.index(0)] if 0 in seeds else np.full(len(diams), np.nan))
    ds["n_particles"] = ("diameter_mm", n)
    ds["held_out"] = ("diameter_mm", np.array([any(math.isclose(x, h) for h in held_out_mm) for x in diams]))
    ds["curve_only"] = ("diameter_mm", np.array([any(math.isclose(x, c) for c in curve_only_mm)
                                                 for x in diams]))
    a = runs[0].attrs
    ds.attrs.update({"l0_mm": float(a["param_l0_mm"]), "k": float(a["param_k"]),
                     "perturb_l0": max(float(d.attrs["perturb_l0"]) for d in runs)})
    return finish_dataset(ds, "Reference velocity of each droplet size u_ref(D) (l0 = "
                          f"{float(a['param_l0_mm']):g} mm, k = {float(a['param_k']):g})",
                          context="size_k", history=False)


def map_entry(config, l0_mm, diameter_mm, target_m_s, k_ref, search_ds=None):
    """One (l0, D) of the map as a dict of the k_map table's variables."""
    method = map_method(config, l0_mm, diameter_mm)
    n = droplet_particle_count(float(l0_mm) * 1e-3, float(diameter_mm) * 1e-3)
    row = {"k_opt": math.nan, "k_opt_std": math.nan, "velocity_at_k_opt": math.nan,
           "residual_rel": math.nan, "contact_fraction": math.nan, "n_runs": 0,
           "n_particles": n, "method": method, "search_status": "", "target_velocity": target_m_s}
    if method == "reference":
        row.update(k_opt=float(k_ref), velocity_at_k_opt=target_m_s, residual_rel=0.0)
    elif method == "single_particle":
        row.update(k_opt=single_particle_k(l0_mm, target_m_s, config["optimal_k"]["angle_deg"]),
                   residual_rel=0.0)
    elif method == "search":
        s = search_ds
        row.update(k_opt=float(s.k_opt), k_opt_std=float(s.k_opt_std),
                   velocity_at_k_opt=float(s.velocity_at_k_opt), residual_rel=float(s.residual_rel),
                   contact_fraction=float(s.contact_fraction), n_runs=int(s.n_runs),
                   search_status=str(s.attrs["search_status"]))
        if not math.isfinite(row["k_opt"]):
            # no k gives u_ref(D) (two states straddle it): the map needs a k where the droplet
            # exists, so the k whose starts come closest on average; residual_rel says how far
            k, u, c = closest_mean_k(s)
            row.update(k_opt=k, velocity_at_k_opt=u, contact_fraction=c,
                       residual_rel=u / target_m_s - 1.0, search_status="no_root")
    return row


def reference_curve(reference):
    """(diameters_mm, u_ref): u_ref(D) of every size of the size_reference table that is
    not held out, the curve the size model interpolates along."""
    keep = ~reference.held_out.values.astype(bool)
    return (reference.diameter_mm.values[keep].astype(float), reference.u_ref.values[keep].astype(float),
            reference.u_ref_std.values[keep].astype(float))


def lone_particle_k(config, l0_mm, curve_d_mm, curve_u):
    """eq. 18 with u_ref at a lone particle's equivalent diameter sqrt(4/pi) l0 (NaN at the
    reference l0, where every size has the reference k)."""
    if l0_str(l0_mm) == l0_str(config["reference"]["l0_mm"]):
        return math.nan
    d_eq = math.sqrt(4.0 / math.pi) * float(l0_mm)
    return single_particle_k(l0_mm, u_ref_interpolant(curve_d_mm, curve_u)(d_eq),
                             config["optimal_k"]["angle_deg"])


def k_map_table(config, entries, u_ref_by_d, curve=None):
    """entries: {(l0_mm, D): map_entry}. Dims (l0_mm, diameter_mm), with u_ref(D) and, per
    D, the Mode C slope of log k against log l0 over the l0 where the droplet is in Mode C.
    curve: (diameters, u_ref, u_ref_std) of reference_curve: stored on curve_diameter_mm,
    with the lone particle's k per l0 (lone_particle_k)."""
    l0s = sorted({k[0] for k in entries})
    ds_ = sorted({k[1] for k in entries})
    dims = ("l0_mm", "diameter_mm")
    ds = xr.Dataset(coords={"l0_mm": ("l0_mm", l0s), "diameter_mm": ("diameter_mm", ds_)})
    for name in ("k_opt", "k_opt_std", "velocity_at_k_opt", "residual_rel", "contact_fraction",
                 "target_velocity"):
        ds[name] = (dims, np.array([[entries[(a, b)][name] for b in ds_] for a in l0s], float))
    for name in ("n_particles", "n_runs"):
        ds[name] = (dims, np.array([[entries[(a, b)][name] for b in ds_] for a in l0s], np.int64))
    for name in ("method", "search_status"):
        ds[name] = (dims, np.array([[entries[(a, b)][name] for b in ds_] for a in l0s], dtype=str))
    ds["u_ref"] = ("diameter_mm", np.array([u_ref_by_d[b][0] for b in ds_]))
    ds["u_ref_std"] = ("diameter_mm", np.array([u_ref_by_d[b][1] for b in ds_]))
    ds["k_theory_single"] = (dims, np.array([[single_particle_k(a, u_ref_by_d[b][0],
                                                                 config["optimal_k"]["angle_deg"])
                                              for b in ds_] for a in l0s]))
    slope, first_c = [], []
    contact_c = float(config["optimal_k"]["contact_mode_c"])
    ds["mode_c"] = (dims, np.isfinite(ds.k_opt.values) & ((ds.method.values == "single_particle")
                                                          | (ds.contact_fraction.values >= contact_c)))
    for j, _d in enumerate(ds_):
        k = ds.k_opt.values[:, j]
        cf = ds.contact_fraction.values[:, j]
        single = ds.method.values[:, j] == "single_particle"
        mode_c = np.isfinite(k) & (single | (cf >= contact_c))
        first_c.append(float(np.array(l0s)[mode_c][0]) if mode_c.any() else math.nan)
        sel = mode_c & (np.array(l0s) > 0)
        slope.append(float(line_fit(log(np.array(l0s)[sel]), log(k[sel]))[0])
                     if sel.sum() >= 2 else math.nan)
    if curve is not None:
        cd, cu, cs = curve
        ds = ds.assign_coords(curve_diameter_mm=("curve_diameter_mm", np.asarray(cd, float)))
        ds["u_ref_curve"] = ("curve_diameter_mm", np.asarray(cu, float))
        ds["u_ref_curve_std"] = ("curve_diameter_mm", np.asarray(cs, float))
        ds["k_single"] = ("l0_mm", np.array([lone_particle_k(config, a, cd, cu) for a in l0s]))
        ds["u_ref_single"] = ("l0_mm", np.array([u_ref_interpolant(cd, cu)(math.sqrt(4.0 / math.pi) * a)
                                                 for a in l0s]))
        ds.attrs["interpolation"] = ("along the u_ref curve: C = k u_ref log-log between the calibrated "
                                     "sizes and the lone particle, k = C / u_ref(D) (mps.k_map)")
    ds["mode_c_slope"] = ("diameter_mm", np.array(slope))
    ds["mode_c_first_l0_mm"] = ("diameter_mm", np.array(first_c))
    ds.attrs["mode_c_rule"] = (f"Mode C where the droplet is one particle or its wall-contact fraction at "
                               f"k_opt is >= {contact_c:g} (optimal_k.contact_mode_c)")
    return finish_dataset(ds, "Calibration map k_opt(l0, D): the k of each spacing and droplet "
                          "size that reproduces the reference velocity u_ref(D)", context="size_k",
                          history=False)


def size_check_table(runs, reference):
    """Dims (k_model, diameter_mm, l0_mm[, seed]): each held-out droplet against its u_ref(D).

    Every start (seed 0 the exact layout, the others perturbed as the reference's are) is
    kept as start_*; terminal_velocity is their mean and terminal_velocity_std their
    scatter, the same statistics as u_ref and u_ref_std. within_scatter (finish_check):
    |u - u_ref| <= max(2 u_ref_std, rel_tol u_ref), rel_tol the search's tolerance (the
    accuracy the map was built to)."""
    def key(d):
        return (str(d.attrs.get("k_model", "constant")), round(float(d.attrs["diameter_mm"]), 3),
                round(float(d.attrs["param_l0_mm"]), 3))
    models = sorted({key(d)[0] for d in runs})
    diams = sorted({key(d)[1] for d in runs})
    l0s = sorted({key(d)[2] for d in runs})
    seeds = sorted({int(d.attrs.get("seed", 0)) for d in runs})
    shape = (len(models), len(diams), len(l0s), len(seeds))
    u, kk, c = (np.full(shape, np.nan) for _ in range(3))
    n = np.zeros(shape[:3], np.int64)
    for d in runs:
        m, dd, l0 = key(d)
        idx = (models.index(m), diams.index(dd), l0s.index(l0))
        j = seeds.index(int(d.attrs.get("seed", 0)))
        n[idx] = int(d.n_particles)
        if d.attrs.get("status", "ok") != "ok":
            continue                      # a start that did not end ok counts in none of the means
        u[idx + (j,)] = float(d.terminal_velocity)
        kk[idx + (j,)] = float(d.k_main_cluster) if "k_main_cluster" in d else float(d.attrs["param_k"])
        c[idx + (j,)] = float(d.contact_fraction_terminal)
    dims = ("k_model", "diameter_mm", "l0_mm")
    ds = xr.Dataset(coords={"k_model": ("k_model", models), "diameter_mm": ("diameter_mm", diams),
                            "l0_mm": ("l0_mm", l0s), "seed": ("seed", seeds)})
    ds["start_velocity"] = (dims + ("seed",), u)
    ds["start_k_used"] = (dims + ("seed",), kk)
    ds["start_contact_fraction"] = (dims + ("seed",), c)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # an (l0, D) with no start ok: NaN
        ds["terminal_velocity"] = (dims, np.nanmean(u, axis=-1))
        ds["terminal_velocity_std"] = (dims, np.nanstd(u, axis=-1))
        ds["k_used"] = (dims, np.nanmean(kk, axis=-1))
        ds["contact_fraction"] = (dims, np.nanmean(c, axis=-1))
    ds["n_starts"] = (dims, np.isfinite(u).sum(axis=-1))
    ds["n_particles"] = (dims, n)
    ref = reference.sel(diameter_mm=diams)
    ds["u_ref"] = ("diameter_mm", ref.u_ref.values)
    ds["u_ref_std"] = ("diameter_mm", ref.u_ref_std.values)
    err = ds.terminal_velocity.values - ref.u_ref.values[None, :, None]
    ds["error_rel"] = (dims, err / ref.u_ref.values[None, :, None])
    ds["start_error_rel"] = (dims + ("seed",), u / ref.u_ref.values[None, :, None, None] - 1.0)
    # what the lattice makes of the size: N l0^2 against the circle's pi D^2 / 4
    ds["volume_ratio"] = (dims, lattice_volume_ratio(n, np.asarray(l0s)[None, None, :],
                                                     np.asarray(diams)[None, :, None]))
    return ds


def finish_check(ds, rel_tol):
    tol = np.maximum(2.0 * ds.u_ref_std.values, rel_tol * ds.u_ref.values)
    ds["within_scatter_tolerance"] = ("diameter_mm", tol)
    err = np.abs(ds.error_rel.values * ds.u_ref.values[None, :, None])
    ds["within_scatter"] = (ds.error_rel.dims, err <= tol[None, :, None])
    ds.attrs["within_scatter_rule"] = (f"|u - u_ref| <= max(2 u_ref_std, {rel_tol:g} u_ref) "
                                       "(u: mean of the held-out starts; u_ref_std: scatter of the "
                                       "reference starts; rel_tol: the search's)")
    return finish_dataset(ds, "Held-out droplet sizes at every l0: the size-aware k against the constant k",
                          context="size_k", history=False)


def target_tolerance(config):
    return float(config["optimal_k"]["rel_tol"])


def flow_versus(constant, size):
    """The flow against the reference with each k model (outputs of
    mps.flow_reference.versus_reference), one table with a k_model column."""
    parts = []
    for model, ds in (("constant", constant), ("size", size)):
        d = ds.copy()
        d["k_model"] = ("case", np.array([model] * d.sizes["case"]))
        parts.append(d)
    out = xr.concat(parts, dim="case")
    out = out.assign_coords(case=("case", np.arange(out.sizes["case"])))
    return finish_dataset(out, "Water flow against the reference (l0 = 0.2 mm) with the constant and "
                          "the size-aware k", context="size_k", history=False)
