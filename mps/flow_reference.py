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
from .variables import finish_dataset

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
        c = out.setdefault(key, {"vx": [], "size": [], "h": [], "top": [], "run_means": [], "ejections": 0,
                                 "delivered": [], "wall_time_s": [], "pps": [], "runs": 0,
                                 "runs_ok": 0, "alive_max": 0, "queue_end": 0, "deferred": 0,
                                 "fast": 0})
        c["runs"] += 1
        if d.attrs.get("status", "") != "ok":
            continue
        c["runs_ok"] += 1
        c["vx"].append(np.asarray(d.crossing_vx.values, float))
        c["run_means"].append(float(np.mean(d.crossing_vx.values)) if d.crossing_vx.size else np.nan)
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


SCALARS = ("vx_mean", "vx_std", "seed_mean_std", "n_m", "single_fraction", "one_layer_fraction",
           "wall_contact_fraction", "cluster_size_median", "layers_median", "ejections_total",
           "fast_total", "delivered_inflow_mean", "queue_end_total", "wall_time_mean_s",
           "particle_steps_per_s_mean", "alive_max", "runs", "runs_ok")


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
            "alive_max": c["alive_max"], "runs": c["runs"], "runs_ok": c["runs_ok"],
            "seed_mean_std": seed_scatter(c["run_means"])})
        for name in SCALARS:
            rows[name].append(s[name])
        hist.append(np.histogram(c["vx"], bins=VELOCITY_BINS_M_S)[0])
        classes.append(L.size_class_counts(c["size"]))
    centres = 0.5 * (VELOCITY_BINS_M_S[1:] + VELOCITY_BINS_M_S[:-1])
    ds = xr.Dataset(coords={"case": ("case", np.arange(len(keys))),
                            "velocity_bin": ("velocity_bin", centres),
                            "size_class": ("size_class", list(L.SIZE_CLASS_LABELS))})
    ds["inlet"] = ("case", [k[0] for k in keys])
    ds["l0_mm"] = ("case", [k[1] for k in keys])
    ds["k"] = ("case", [k[2] for k in keys])
    ds["inflow_mm2_s"] = ("case", [k[3] for k in keys])
    for name in SCALARS:
        ds[name] = ("case", np.asarray(rows[name], dtype=float))
    ds["velocity_histogram"] = (("case", "velocity_bin"), np.asarray(hist, dtype=np.int64).reshape(
        len(keys), len(centres)))
    ds["size_class_count"] = (("case", "size_class"), np.asarray(classes, dtype=np.int64).reshape(
        len(keys), len(L.SIZE_CLASSES)))
    finish_dataset(ds, title, context="flow_reference", history=False, writer="mps.flow_reference")
    return ds, cases


def _finite(values):
    m = np.asarray(values, dtype=float)
    return m[np.isfinite(m)]


def seed_scatter(run_means, ddof=0):
    """Seed-to-seed scatter of a case's mean: the standard deviation (population, as
    flow_stats' seed_mean_std; ddof=1 for a standard error) of the runs' own line means;
    NaN with fewer than two finite runs."""
    m = _finite(run_means)
    return float(np.std(m, ddof=ddof)) if m.size > 1 else float("nan")


def mean_difference_se(a_run_means, b_run_means):
    """Standard error (m/s) of the difference of two cases' means from their seed scatter:
    sqrt(s_a^2 / n_a + s_b^2 / n_b) with s the sample std of the runs' means; NaN unless
    both have two runs or more."""
    terms = []
    for m in (_finite(a_run_means), _finite(b_run_means)):
        if m.size < 2:
            return float("nan")
        terms.append(np.var(m, ddof=1) / m.size)
    return float(np.sqrt(sum(terms)))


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
        rows.append((key, mc, mr, sc, sr, L.wasserstein1(c["vx"], ref["vx"]), tc, tr,
                     mean_difference_se(c["run_means"], ref["run_means"]) / mr))
    n = len(rows)
    ds = xr.Dataset(coords={"case": ("case", np.arange(n))})
    ds["inlet"] = ("case", [r[0][0] for r in rows])
    ds["l0_mm"] = ("case", [r[0][1] for r in rows])
    ds["k"] = ("case", [r[0][2] for r in rows])
    ds["inflow_mm2_s"] = ("case", [r[0][3] for r in rows])
    for i, name in enumerate(("vx_mean", "reference_vx_mean", "vx_std", "reference_vx_std",
                              "wasserstein1_m_s", "wall_time_mean_s", "reference_wall_time_mean_s",
                              "mean_error_se"),
                             start=1):
        ds[name] = ("case", np.array([r[i] for r in rows], dtype=float))
    ds["mean_error"] = ("case", (ds.vx_mean - ds.reference_vx_mean).values / ds.reference_vx_mean.values)
    ds["std_error_m_s"] = ("case", (ds.vx_std - ds.reference_vx_std).values)
    ds["wall_time_ratio"] = ("case", ds.reference_wall_time_mean_s.values / ds.wall_time_mean_s.values)
    finish_dataset(ds, "Water flow: coarse resolutions against the reference (l0 = 0.2 mm)",
                   context="flow_reference", history=False, writer="mps.flow_reference")
    return ds


def run_file_name(inlet, l0_mm, k, inflow_mm2_s, seed):
    """Run-file path below the runs directory (keys spelled in mps.study.cases.RUN_FILES)."""
    from .study import cases
    return cases.RUN_FILES["flow_study"].format(inlet=inlet, l0=cases.l0_str(l0_mm), k=cases.k_str(k),
                                               q=cases.inflow_str(inflow_mm2_s), seed=int(seed))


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
    ds = xr.Dataset(coords={"l0_mm": ("l0_mm", np.array(l0s))})
    for name, values in rows.items():
        ds[name] = ("l0_mm", np.asarray(values, dtype=float))
    finish_dataset(ds, "Water flow: regime change with inflow per resolution",
                   context="flow_reference", history=False, writer="mps.flow_reference")
    return ds
