"""The study's tables, each from its per-run Datasets: one function per table.

Variable metadata (units, long_name) comes from mps.variables; `finish_dataset`
adds it with the provenance and the config."""

import math

import numpy as np
import pandas as pd
import xarray as xr

from ..variables import finish_dataset
from .analysis import main_cluster, terminal_scalars
from .cases import TARGET_VELOCITY_M_S


def angle_k_table(datasets, config=None):
    """dims (angle_deg, k): terminal velocity, contact angles, contact fraction, status."""
    rows = []
    for ds in datasets:
        rows.append({"angle_deg": float(ds.attrs["param_angle_deg"]), "k": float(ds.attrs["param_k"]),
                     "l0_mm": float(ds.attrs["param_l0_mm"]),
                     "advancing_angle": float(ds.advancing_angle),
                     "receding_angle": float(ds.receding_angle),
                     "n_particles": int(ds.n_particles), **terminal_scalars(ds)})
    df = pd.DataFrame(rows)
    l0s = sorted(df["l0_mm"].unique())
    df = df.sort_values(["angle_deg", "k"]).set_index(["angle_deg", "k"])
    out = xr.Dataset()
    for col in ("terminal_velocity", "terminal_drift", "contact_fraction", "advancing_angle",
                "receding_angle", "n_detached_max", "n_particles", "wall_time_s", "status"):
        da = df[col].to_xarray()
        out[col] = (("angle_deg", "k"), (da.astype(str) if col == "status" else da).values)
    out = out.assign_coords(angle_deg=("angle_deg", sorted(df.index.levels[0])),
                            k=("k", sorted(df.index.levels[1])))
    out["contact_angle_hysteresis"] = (("angle_deg", "k"), (out.advancing_angle - out.receding_angle).values)
    out = out.assign_coords(l0_mm=((), l0s[0] if len(l0s) == 1 else math.nan))
    return finish_dataset(out, "terminal velocity against slope angle and roughness k", config, datasets,
                          context="angle_k")


OPTIMAL_K_VARS = ["k_opt", "k_opt_std", "velocity_at_k_opt", "velocity_std", "residual", "residual_rel",
                  "contact_fraction", "contact_fraction_min", "contact_fraction_max", "n_crossings",
                  "k_cross_min", "k_cross_max", "spread_k", "velocity_spread", "k_first_guess", "k_theory",
                  "n_runs", "n_seeds", "n_particles", "volume_mm2", "search_wall_time_s"]


def optimal_k_table(searches, mode_f_count=4, config=None):
    """(optimal_k, optimal_k_runs): one row per l0, and every run of every search."""
    searches = sorted(searches, key=lambda d: float(d.attrs["l0_mm"]))
    l0 = np.array([float(d.attrs["l0_mm"]) for d in searches])
    out = xr.Dataset(coords={"l0_mm": ("l0_mm", l0)})
    dim = int(searches[0].attrs.get("dim", 2))
    for name in OPTIMAL_K_VARS:
        name = "volume_mm3" if name == "volume_mm2" and dim == 3 else name
        out[name] = ("l0_mm", np.array([d[name].values.item() for d in searches]))
    out["n_particles"] = out["n_particles"].astype(int)
    out["mode"] = ("l0_mm", np.array(["F" if i < mode_f_count else "C" for i in range(len(l0))]),
                   {"comment": f"the {mode_f_count} smallest l0: F, the others: C"})
    for name, key in (("mode_by_contact", "mode_by_contact"), ("search_status", "search_status"),
                      ("search_notes", "notes")):
        out[name] = ("l0_mm", np.array([d.attrs[key] for d in searches]))
    target = float(searches[0].target_velocity)
    out.attrs["target_velocity_m_s"] = target
    out.attrs["mode_f_count"] = int(mode_f_count)
    if dim != 2:
        out.attrs["dim"] = dim
    finish_dataset(out, "optimal roughness k per initial particle distance", config, searches,
                   context="optimal_k")
    runs = []
    for d in searches:
        df = pd.DataFrame({c[4:]: d[c].values for c in d.data_vars if c.startswith("run_")})
        df.insert(0, "l0_mm", float(d.attrs["l0_mm"]))
        runs.append(df)
    df = pd.concat(runs, ignore_index=True)
    rt = xr.Dataset(coords={"run": ("run", np.arange(len(df)))})
    for col in df.columns:
        rt[col] = ("run", df[col].values.astype(str) if df[col].dtype == object else df[col].values)
    rt.attrs["target_velocity_m_s"] = target
    finish_dataset(rt, "every droplet run of the optimal-k searches", config, searches,
                   context="optimal_k_runs")
    return out, rt


def shapes_table(datasets, config=None):
    """dims (l0_mm, particle): positions at the snapshot (x relative to the main cluster's centroid)."""
    datasets = sorted(datasets, key=lambda d: float(d.attrs["param_l0_mm"]))
    nmax = max(int(d.sizes["particle"]) for d in datasets)
    l0 = [float(d.attrs["param_l0_mm"]) for d in datasets]
    x = np.full((len(datasets), nmax), np.nan)
    y = np.full_like(x, np.nan)
    vx = np.full_like(x, np.nan)
    for i, d in enumerate(datasets):
        xs, ys = d.snapshot_x.values[-1], d.snapshot_y.values[-1]
        main = main_cluster(xs, ys, float(d.attrs["param_re"]) * l0[i] * 1e-3)
        cx = np.mean(xs[main]) if len(main) else 0.0
        n = len(xs)
        x[i, :n] = (xs - cx) * 1e3
        y[i, :n] = ys * 1e3
        vx[i, :n] = d.snapshot_vx.values[-1]
    out = xr.Dataset(coords={"l0_mm": ("l0_mm", l0), "particle": ("particle", np.arange(nmax))})
    dims = ("l0_mm", "particle")
    out["x"] = (dims, x)
    out["y"] = (dims, y)
    out["vx"] = (dims, vx)
    scalars = {"k": [float(d.attrs["param_k"]) for d in datasets],
               "n_particles": [d["n_particles"].values.item() for d in datasets],
               "advancing_angle": [d["advancing_angle"].values.item() for d in datasets],
               "receding_angle": [d["receding_angle"].values.item() for d in datasets],
               "contact_fraction": [float(d.contact_fraction_terminal) for d in datasets],
               "velocity": [float(d.vx[-1]) for d in datasets]}
    for name, vals in scalars.items():
        out[name] = ("l0_mm", np.array(vals))
    out.attrs["snapshot_time_s"] = float(datasets[0].snapshot_time.values[-1])
    return finish_dataset(out, f"droplet shapes at t = {out.attrs['snapshot_time_s']:g} s", config, datasets,
                          context="shapes")


def reference_table(ds, target=TARGET_VELOCITY_M_S, config=None):
    """The reference droplet's numbers (scalars)."""
    u = float(ds.terminal_velocity)
    vals = {"l0_mm": float(ds.attrs["param_l0_mm"]), "angle_deg": float(ds.attrs["param_angle_deg"]),
            "k": float(ds.attrs["param_k"]), "terminal_velocity": u, "target_velocity": float(target),
            "residual": u - float(target), "terminal_drift": float(ds.terminal_drift),
            "contact_fraction": float(ds.contact_fraction_terminal),
            "advancing_angle": float(ds.advancing_angle), "receding_angle": float(ds.receding_angle),
            "n_particles": int(ds.n_particles), "wall_time_s": float(ds.wall_time_s)}
    out = xr.Dataset({name: ((), v) for name, v in vals.items()})
    out.attrs["status"] = ds.attrs.get("status", "unknown")
    if "k_source" in ds.attrs:       # "k_opt", the config's reference.k, or the search's fallback
        out.attrs["k_source"] = ds.attrs["k_source"]
    title = f"reference droplet (l0 = {vals['l0_mm']:g} mm, alpha = {vals['angle_deg']:g} deg)"
    return finish_dataset(out, title,
                          config, [ds], context="reference")


def _flow_rows(datasets):
    rows, pooled = [], {}
    for d in datasets:
        key = int(d.attrs["case"])
        ok = d.attrs.get("status", "") == "ok"
        rows.append({"case": key, "seed": int(d.attrs["seed"]),
                     "l0_mm": float(d.attrs["param_l0_mm"]), "k": float(d.attrs["param_k"]),
                     "inflow_mm2_s": float(d.attrs["inflow_mm2_s"]),
                     "hard_case": int(d.attrs.get("hard_case", 0)),
                     "mean": float(d.line_vx_mean), "std": float(d.line_vx_std),
                     "count": int(d.line_count), "created": int(d.created),
                     "ejections": int(d.ejections) if "ejections" in d else -1,
                     "delivered_inflow": float(d.delivered_inflow_mm2_s),
                     "wall_time_s": float(d.wall_time_s), "ok": int(ok)})
        if ok:
            pooled.setdefault(key, []).append(np.asarray(d.crossing_vx.values, float))
    return pd.DataFrame(rows).sort_values(["case", "seed"]), pooled


def _flow_pooled(df, pooled, cases):
    agg = {k: [] for k in ("vx_mean", "vx_std", "n_m", "seed_mean_mean", "seed_mean_std", "n_seeds_ok",
                           "ejections_total", "delivered_inflow_mean")}
    for c in cases:
        v = np.concatenate(pooled.get(c, [np.array([])]))
        grp = df[df["case"] == c]
        okm = grp[grp["ok"] == 1]["mean"].values
        agg["vx_mean"].append(float(np.mean(v)) if len(v) else math.nan)
        agg["vx_std"].append(float(np.std(v)) if len(v) else math.nan)
        agg["n_m"].append(int(len(v)))
        agg["seed_mean_mean"].append(float(np.nanmean(okm)) if np.isfinite(okm).any() else math.nan)
        agg["seed_mean_std"].append(float(np.nanstd(okm)) if np.isfinite(okm).sum() > 1 else math.nan)
        agg["n_seeds_ok"].append(int(grp["ok"].sum()))
        agg["ejections_total"].append(int(grp["ejections"].clip(lower=0).sum()))
        agg["delivered_inflow_mean"].append(float(grp["delivered_inflow"].mean()))
    return agg


def flow_table(datasets, config=None):
    """Per case and seed (dims case, seed), and per case pooled over every seed's crossings."""
    df, pooled = _flow_rows(datasets)
    cases = sorted(df["case"].unique())
    seeds = sorted(df["seed"].unique())
    idx = df.set_index(["case", "seed"])
    out = xr.Dataset(coords={"case": ("case", np.array(cases)), "seed": ("seed", np.array(seeds))})
    for col in ("mean", "std", "count", "created", "ejections", "delivered_inflow", "wall_time_s", "ok"):
        da = idx[col].to_xarray().reindex(case=cases, seed=seeds)
        out[f"seed_{col}"] = (("case", "seed"), da.values)
    first = df.groupby("case").first()
    for col in ("l0_mm", "k", "inflow_mm2_s", "hard_case"):
        out = out.assign_coords({col: ("case", first.loc[cases, col].values)})
    for name, vals in _flow_pooled(df, pooled, cases).items():
        out[name] = ("case", np.array(vals))
    return finish_dataset(out, "flow velocity at the measurement line (Table 3, Figs. 7-8)", config, datasets,
                          context="flow_stats")


def drift_table(runs, config=None):
    """vx(t) of one droplet per l0 (at its optimal k): the terminal-velocity drift figure.

    dims (l0_mm, time); per l0 the k, the terminal velocity, its window and the
    drift (least-squares slope of vx over the window) and the relative change
    of vx across the window, drift * window / u.
    """
    runs = sorted(runs, key=lambda d: float(d.attrs["param_l0_mm"]))
    times = runs[0].time.values
    for d in runs:
        if d.time.size != times.size or not np.allclose(d.time.values, times):
            raise ValueError("drift table: runs with different sampling times")
    l0 = [float(d.attrs["param_l0_mm"]) for d in runs]
    ds = xr.Dataset(coords={"l0_mm": ("l0_mm", l0), "time": ("time", times)})
    for name in ("vx", "contact_fraction", "n_detached"):
        ds[name] = (("l0_mm", "time"), np.array([d[name].values for d in runs]))
    u = np.array([float(d.terminal_velocity) for d in runs])
    drift = np.array([float(d.terminal_drift) for d in runs])
    w0 = np.array([float(d.terminal_velocity.attrs["window_start_s"]) for d in runs])
    w1 = np.array([float(d.terminal_velocity.attrs["window_end_s"]) for d in runs])
    for name, vals in (("k", [float(d.attrs["param_k"]) for d in runs]), ("terminal_velocity", u),
                       ("terminal_drift", drift), ("relative_change", drift * (w1 - w0) / u),
                       ("window_start_s", w0), ("window_end_s", w1)):
        ds[name] = ("l0_mm", np.asarray(vals))
    angles = {float(d.attrs["param_angle_deg"]) for d in runs}
    if len(angles) == 1:  # the figure's title says it
        ds.attrs["angle_deg"] = angles.pop()
    return finish_dataset(ds, "terminal-velocity drift: vx(t) per l0 at its optimal k", config,
                          context="drift")
