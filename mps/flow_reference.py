"""Tables of the water flow against a fine-resolution reference (beyond the paper).

A coarse flow is only as good as its agreement with a fine one: the reference
is the finest resolution the study affords (l0 = 0.2 mm, the droplet study's
reference, with its k), at the same inflows. Each table is built from run
files of `mps.api.run_flow` (one per case and seed); seeds are pooled as in the
paper's Fig. 7 and 8 (Kushiya et al., section 4).

- `line_table`: per case (inlet, l0, k, inflow) the line statistics of
  mps.line_statistics.summary, ejections, delivered rate, wall time, cost,
  a velocity histogram and the crossings per cluster-size class.
- `versus_reference`: every coarse case against the reference at the same
  inflow and inlet: error of the mean and of the standard deviation, the
  Wasserstein-1 distance of the velocity distributions, the wall-time ratio.
- `regime_exponent`: b of u ~ Q^b over the inflows where the mean grows.
"""

import numpy as np
import xarray as xr

from . import line_statistics as L

VELOCITY_BINS_M_S = np.linspace(0.0, 1.5, 61)   # 25 mm/s bins for the distribution figure


def case_key(ds):
    a = ds.attrs
    return (str(a.get("inlet_inlet", "column")), round(float(a["param_l0_mm"]), 3),
            round(float(a["param_k"]), 3), round(float(a["inflow_mm2_s"]), 3))


def pooled(datasets):
    """{case key: dict of pooled crossing arrays and per-run scalars} (runs that ended ok)."""
    out = {}
    for d in datasets:
        key = case_key(d)
        c = out.setdefault(key, {"vx": [], "size": [], "h": [], "top": [], "ejections": 0,
                                 "delivered": [], "wall_time_s": [], "pps": [], "runs": 0,
                                 "runs_ok": 0, "alive_max": 0, "queue_end": 0, "deferred": 0,
                                 "fast": 0})
        c["runs"] += 1
        if d.attrs.get("status", "") != "ok":
            continue
        c["runs_ok"] += 1
        c["vx"].append(np.asarray(d.crossing_vx.values, float))
        c["size"].append(np.asarray(d.crossing_cluster_size.values, np.int64))
        c["h"].append(np.asarray(d.crossing_height.values, float))
        c["top"].append(np.asarray(d.crossing_cluster_top.values, float))
        c["ejections"] += int(d.ejections)
        c["fast"] += int(d.fast_particles) if "fast_particles" in d else 0
        c["delivered"].append(float(d.delivered_inflow_mm2_s))
        c["wall_time_s"].append(float(d.wall_time_s))
        c["pps"].append(float(d.particle_steps_per_s))
        c["alive_max"] = max(c["alive_max"], int(np.max(d.n_alive.values)) if d.sizes.get("time") else 0)
        c["queue_end"] += int(d.queue_end)
        c["deferred"] += int(d.deferred)
    for c in out.values():
        for name in ("vx", "size", "h", "top"):
            c[name] = np.concatenate(c[name]) if c[name] else np.zeros(0)
    return out


SCALARS = {
    # name: (units, long_name)
    "vx_mean": ("m s-1", "mean x-velocity of all crossings of all seeds"),
    "vx_std": ("m s-1", "standard deviation (population) of the crossing x-velocities"),
    "n_m": ("1", "crossings of the line, all seeds (N_m)"),
    "single_fraction": ("1", "fraction of crossings by single particles (cluster of 1)"),
    "one_layer_fraction": ("1", "fraction of crossings by one-layer clusters (chains on the wall)"),
    "wall_contact_fraction": ("1", "fraction of crossing particles touching the wall (< 1.5 l0)"),
    "cluster_size_median": ("1", "median size of the crossing particles' clusters"),
    "layers_median": ("1", "median layers (round(top / l0)) of the crossing particles' clusters"),
    "ejections_total": ("1", "particles ever faster than 3 x 0.47 m/s or above the inlet band"),
    "fast_total": ("1", "particles ever faster than 3 x 0.47 m/s, splashes included"),
    "delivered_inflow_mean": ("mm2 s-1", "delivered inflow (created l0^2 / t), mean over seeds"),
    "queue_end_total": ("1", "creations still waiting at the end (inlet clogged), all seeds"),
    "wall_time_mean_s": ("s", "wall-clock time of one run's time loop, mean over seeds"),
    "particle_steps_per_s_mean": ("s-1", "particle-steps per second, mean over seeds"),
    "alive_max": ("1", "most particles in the domain at a sample time, any seed"),
    "runs": ("1", "runs of the case"),
    "runs_ok": ("1", "runs that ended with status ok"),
}


def line_table(datasets, title):
    """One row per case (dims: case), with the velocity histogram and size classes."""
    cases = pooled(datasets)
    keys = sorted(cases)
    rows = {name: [] for name in SCALARS}
    hist = []
    classes = []
    for key in keys:
        c = cases[key]
        l0_m = key[1] * 1e-3
        s = L.summary(c["vx"], c["size"], c["h"], c["top"], l0_m)
        s.update({
            "ejections_total": c["ejections"], "fast_total": c["fast"],
            "delivered_inflow_mean": float(np.mean(c["delivered"])) if c["delivered"] else np.nan,
            "queue_end_total": c["queue_end"],
            "wall_time_mean_s": float(np.mean(c["wall_time_s"])) if c["wall_time_s"] else np.nan,
            "particle_steps_per_s_mean": float(np.mean(c["pps"])) if c["pps"] else np.nan,
            "alive_max": c["alive_max"], "runs": c["runs"], "runs_ok": c["runs_ok"]})
        for name in SCALARS:
            rows[name].append(s[name])
        hist.append(np.histogram(c["vx"], bins=VELOCITY_BINS_M_S)[0])
        classes.append(L.size_class_counts(c["size"]))
    centres = 0.5 * (VELOCITY_BINS_M_S[1:] + VELOCITY_BINS_M_S[:-1])
    ds = xr.Dataset(coords={
        "case": ("case", np.arange(len(keys)), {"long_name": "case index"}),
        "velocity_bin": ("velocity_bin", centres, {"units": "m s-1",
                                                   "long_name": "centre of a 25 mm/s velocity bin"}),
        "size_class": ("size_class", list(L.SIZE_CLASS_LABELS),
                       {"long_name": "cluster-size class of the crossing particle (particles)"}),
    })
    ds["inlet"] = ("case", [k[0] for k in keys], {"long_name": "inlet family (mps flow --inlet)"})
    ds["l0_mm"] = ("case", [k[1] for k in keys], {"units": "mm", "long_name": "particle spacing l0"})
    ds["k"] = ("case", [k[2] for k in keys], {"units": "1", "long_name": "roughness parameter k"})
    ds["inflow_mm2_s"] = ("case", [k[3] for k in keys], {"units": "mm2 s-1", "long_name": "inflow Q"})
    for name, (units, long_name) in SCALARS.items():
        ds[name] = ("case", np.asarray(rows[name], dtype=float), {"units": units, "long_name": long_name})
    ds["velocity_histogram"] = (("case", "velocity_bin"), np.asarray(hist, dtype=np.int64).reshape(
        len(keys), len(centres)), {"units": "1", "long_name": "crossings per velocity bin, all seeds"})
    ds["size_class_count"] = (("case", "size_class"), np.asarray(classes, dtype=np.int64).reshape(
        len(keys), len(L.SIZE_CLASSES)), {"units": "1",
                                           "long_name": "crossings per cluster-size class, all seeds"})
    ds.attrs["title"] = title
    return ds, cases


def versus_reference(coarse, reference):
    """Each coarse case against the reference case of the same inlet and inflow.

    coarse, reference: outputs of `pooled`. Cases without a reference are skipped."""
    ref_by_q = {(k[0], k[3]): v for k, v in reference.items()}
    rows = []
    for key in sorted(coarse):
        ref = ref_by_q.get((key[0], key[3]))
        if ref is None:
            continue
        c = coarse[key]
        mc, mr = (float(np.mean(x)) if len(x) else np.nan for x in (c["vx"], ref["vx"]))
        sc, sr = (float(np.std(x)) if len(x) else np.nan for x in (c["vx"], ref["vx"]))
        tc = float(np.mean(c["wall_time_s"])) if c["wall_time_s"] else np.nan
        tr = float(np.mean(ref["wall_time_s"])) if ref["wall_time_s"] else np.nan
        rows.append((key, mc, mr, sc, sr, L.wasserstein1(c["vx"], ref["vx"]), tc, tr))
    n = len(rows)
    ds = xr.Dataset(coords={"case": ("case", np.arange(n), {"long_name": "coarse case index"})})
    ds["inlet"] = ("case", [r[0][0] for r in rows], {"long_name": "inlet family"})
    ds["l0_mm"] = ("case", [r[0][1] for r in rows], {"units": "mm", "long_name": "particle spacing l0"})
    ds["k"] = ("case", [r[0][2] for r in rows], {"units": "1", "long_name": "roughness parameter k"})
    ds["inflow_mm2_s"] = ("case", [r[0][3] for r in rows], {"units": "mm2 s-1", "long_name": "inflow Q"})
    cols = [("vx_mean", 1, "m s-1", "mean crossing x-velocity"),
            ("reference_vx_mean", 2, "m s-1", "mean crossing x-velocity of the reference"),
            ("vx_std", 3, "m s-1", "std of the crossing x-velocities"),
            ("reference_vx_std", 4, "m s-1", "std of the reference's crossing x-velocities"),
            ("wasserstein1_m_s", 5, "m s-1",
             "Wasserstein-1 distance between the case's and the reference's velocity distributions"),
            ("wall_time_mean_s", 6, "s", "wall time of one run, mean over seeds"),
            ("reference_wall_time_mean_s", 7, "s", "wall time of one reference run, mean over seeds")]
    for name, i, units, long_name in cols:
        ds[name] = ("case", np.array([r[i] for r in rows], dtype=float), {"units": units,
                                                                          "long_name": long_name})
    ds["mean_error"] = ("case", (ds.vx_mean - ds.reference_vx_mean).values / ds.reference_vx_mean.values,
                        {"units": "1", "long_name": "relative error of the mean against the reference"})
    ds["std_error_m_s"] = ("case", (ds.vx_std - ds.reference_vx_std).values,
                           {"units": "m s-1", "long_name": "std minus the reference's std"})
    ds["wall_time_ratio"] = ("case", ds.reference_wall_time_mean_s.values / ds.wall_time_mean_s.values,
                             {"units": "1", "long_name": "reference wall time / case wall time"})
    ds.attrs["title"] = "Water flow: coarse resolutions against the reference (l0 = 0.2 mm)"
    return ds


def run_file_name(inlet, l0_mm, k, inflow_mm2_s, seed):
    """Run-file path below the runs directory (the only place these keys are spelled)."""
    from .study import inflow_str, k_str, l0_str
    return (f"flow_study/inlet={inlet}/l0_mm={l0_str(l0_mm)}/k={k_str(k)}/"
            f"inflow_mm2_s={inflow_str(inflow_mm2_s)}/seed={int(seed)}.nc")


def run_case(inlet, l0_mm, k, inflow_mm2_s, seed, t_end_s, line_mm, angle_deg, **numerics):
    """One seed of one flow case of the reference / regime / inlet studies."""
    from .api import run_flow
    return run_flow(float(l0_mm), float(k), float(inflow_mm2_s), int(seed), angle_deg=float(angle_deg),
                    t_end_s=float(t_end_s), line_mm=float(line_mm), inlet=inlet, **numerics)


def single_particle_speed_m_s(l0_mm, k, u_target_m_s=0.47, angle_deg=50.0):
    """Eq. 17-18: a lone wall-contact particle's terminal speed, u = u_f k_C / k with
    k_C = c l0^2 the Mode C k that gives u_f (c from the solver's own constants)."""
    from .api import constants
    c = constants(1.0, u_f_m_s=u_target_m_s, angle_deg=angle_deg)["mode_c_coefficient"]
    return u_target_m_s * c * float(l0_mm) ** 2 / float(k)


def regime_exponents(table, growth_rel=0.02):
    """Per l0 of a line table: where the mean grows with inflow, and how fast.

    onset: the smallest inflow from which every mean is more than growth_rel above
    the mean at the lowest inflow; b: least squares of log u on log Q from the
    onset on (NaN with fewer than two points); b_all over every inflow. The
    one-layer capacity u_single l0 (mm^2/s) is the most a single layer of wall
    particles at the single-particle speed carries per unit width."""
    from .line_statistics import power_law_exponent
    l0s = sorted(set(np.round(table.l0_mm.values, 3).tolist()))
    rows = {n: [] for n in ("k", "onset_inflow_mm2_s", "b_growth", "b_all",
                            "single_speed_m_s", "one_layer_capacity_mm2_s", "n_inflows")}
    for l0 in l0s:
        sel = np.round(table.l0_mm.values, 3) == l0
        q = table.inflow_mm2_s.values[sel]
        u = table.vx_mean.values[sel]
        order = np.argsort(q)
        q, u = q[order], u[order]
        k = float(table.k.values[sel][0])
        onset = np.nan
        for i in range(1, len(q)):
            if np.all(u[i:] > u[0] * (1.0 + growth_rel)):
                onset = float(q[i])
                break
        grow = q >= onset if np.isfinite(onset) else np.zeros(len(q), dtype=bool)
        # the growth fit starts one inflow before the onset (the last flat point)
        if np.isfinite(onset):
            first = int(np.argmax(grow))
            grow[max(first - 1, 0)] = True
        u1 = single_particle_speed_m_s(l0, k)
        for name, v in (("k", k), ("onset_inflow_mm2_s", onset),
                        ("b_growth", power_law_exponent(q[grow], u[grow])),
                        ("b_all", power_law_exponent(q, u)), ("single_speed_m_s", u1),
                        ("one_layer_capacity_mm2_s", u1 * l0 * 1e3), ("n_inflows", len(q))):
            rows[name].append(v)
    attrs = {"k": ("1", "roughness parameter k"),
             "onset_inflow_mm2_s": ("mm2 s-1", "smallest inflow from which the mean stays more than "
                                    f"{100 * growth_rel:g} % above the lowest inflow's"),
             "b_growth": ("1", "exponent b of u ~ Q^b from the last flat inflow on (film: 2/3)"),
             "b_all": ("1", "exponent b of u ~ Q^b over every inflow"),
             "single_speed_m_s": ("m s-1", "terminal speed of a lone wall particle (eq. 17-18)"),
             "one_layer_capacity_mm2_s": ("mm2 s-1", "most one layer of wall particles carries: "
                                          "u_single l0"),
             "n_inflows": ("1", "inflows measured")}
    ds = xr.Dataset(coords={"l0": ("l0", np.array(l0s), {"units": "mm",
                                                           "long_name": "particle spacing l0"})})
    for name, (units, long_name) in attrs.items():
        ds[name] = ("l0", np.asarray(rows[name], dtype=float), {"units": units, "long_name": long_name})
    ds.attrs["title"] = "Water flow: regime change with inflow per resolution"
    return ds


def write_csv(ds, path, dims=("case",)):
    """Plain CSV (header on line 1) of the variables of `ds` along `dims`, atomically;
    units and long names stay in the netCDF beside it."""
    import os

    from .provenance import atomic_path
    keep = [v for v in ds.data_vars if tuple(ds[v].dims) == tuple(dims)]
    df = ds[keep].to_dataframe()
    tmp = atomic_path(path)
    try:
        df.to_csv(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
