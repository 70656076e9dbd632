"""Sessile drops in 3D: the contact angle fitted to the cap against Young's theta (issue 14
item 2; README "Three dimensions: sessile drops", docs/design.md §5.2).

    python -m mps.tools.sessile3d [--l0 0.5 0.4] [--theta 60 90 120] [--t-end 0.5]
                                  [--diameter 4.8] [--g 9.8] [--csv FILE]

Each run: the 3D droplet scene (a sphere of D on the plane z = 0, mps.scenes.droplet) at
alpha = 0, Young's theta as the wettability (C_fs = C_ff (1 + cos theta) / 2, eq. 10), Hattori's
k = 13.270 l0^2 (eq. 18's 3D value, l0 in mm: it only damps the spreading on a horizontal
plane), the default numerics. Every `--sample` seconds the main cluster's cap is fitted
(mps.contact_angle.cap_contact_angle); theta_fit is the mean over the last `--window` of the
run, with its standard deviation over those samples. Printed per run: N, theta_fit, the
centroid height, the settle time (`settle_time`: from when on the 0.05 s block means of the
fitted angle stay within 3 deg of the window mean and of the centroid height within 0.1 l0), the cap's
volume over N l0^3, detached particles at the end, the wall time.
"""

import argparse
import math
import sys
import time

import numpy as np

from .. import params as P
from ..contact_angle import cap_contact_angle, lattice_cap
from ..scenes.droplet import droplet_positions_3d
from ..simulation import Simulation
from ..wall import plane_wall

MODE_C_3D = 13.270          # k / l0^2 (l0 in mm), mps constants --dim 3
SETTLE_DEG = 3.0
SETTLE_CZ_L0 = 0.1
SETTLE_BLOCK = 5            # samples per block mean (0.05 s at the default sample)


def main_cluster_points(sim):
    """Positions of the main cluster (the largest group of the solver's own cluster labels,
    taken by Simulation.sample) and the number of particles outside it."""
    sim.sample()
    n = sim.n
    parent = sim.work.parent[:n]
    labels, counts = np.unique(parent, return_counts=True)
    main = labels[np.argmax(counts)]
    keep = parent == main
    return sim.pos[:n][keep].copy(), int(n - keep.sum())


def _nanmean(a):
    """Mean of the finite values, NaN (no warning) when there are none (a film: no cap)."""
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.mean()) if len(a) else math.nan


def _nanstd(a):
    a = np.asarray(a, float)
    a = a[np.isfinite(a)]
    return float(a.std()) if len(a) else math.nan


def settle_time(times, thetas, czs, th_mean, cz_mean, l0, block=SETTLE_BLOCK):
    """The start of the first block of `block` samples from which on every block's mean fitted
    angle is within SETTLE_DEG of th_mean and its mean centroid height within SETTLE_CZ_L0 l0
    of cz_mean (block means: the single fits scatter by a few degrees); NaN if the last block
    is not."""
    nb = len(times) // block
    if nb == 0 or not math.isfinite(th_mean):
        return math.nan
    ok = []
    for b in range(nb):
        s = slice(b * block, (b + 1) * block)
        ok.append(abs(_nanmean(thetas[s]) - th_mean) <= SETTLE_DEG
                  and abs(np.mean(czs[s]) - cz_mean) <= SETTLE_CZ_L0 * l0)
    if not ok[-1]:
        return math.nan
    first = nb - 1
    while first > 0 and ok[first - 1]:
        first -= 1
    return float(times[first * block] - (times[1] - times[0] if len(times) > 1 else 0.0))


def sessile_run(l0_mm, theta_deg, t_end_s=0.5, sample_dt_s=0.01, window_s=0.2, diameter_mm=4.8,
                g_m_s2=9.8, k=None, start_cap_deg=None):
    """One sessile drop; returns a dict of the run's numbers and its time series.

    start_cap_deg: None for the sphere start (the 3D droplet scene), else the lattice cap of
    the sphere's volume meeting the contact plane at this angle (mps.contact_angle.lattice_cap):
    a drop that has to recede (start below theta) or spread (above it) to its angle."""
    l0 = l0_mm * 1e-3
    k = MODE_C_3D * l0_mm ** 2 if k is None else k
    p = P.Params(l0_m=l0, dim=3).replace(k=k, angle_deg=0.0, theta_deg=theta_deg, g_m_s2=g_m_s2)
    pos0 = droplet_positions_3d(l0, diameter_mm * 1e-3)
    if start_cap_deg is not None:
        c = math.cos(math.radians(start_cap_deg))
        vol = math.pi * (diameter_mm * 1e-3) ** 3 / 6.0
        radius = (3.0 * vol / (math.pi * (2.0 - 3.0 * c + c ** 3))) ** (1.0 / 3.0)
        pos0 = lattice_cap(l0, radius, start_cap_deg)
    sim = Simulation(p, pos0, plane_wall())
    n_block = max(1, int(round(sample_dt_s / p.numerics.dt_s)))
    n_total = int(round(t_end_s / p.numerics.dt_s))
    times, thetas, czs, vols = [], [], [], []
    t0 = time.perf_counter()
    done = 0
    while done < n_total:
        todo = min(n_block, n_total - done)
        if not sim.advance(todo):
            break
        done += todo
        pts, _ = main_cluster_points(sim)
        fit = cap_contact_angle(pts, l0)
        times.append(done * p.numerics.dt_s)
        thetas.append(fit["theta_deg"])
        czs.append(pts[:, 2].mean())
        vols.append(fit["volume_m3"] / (len(pts) * l0 ** 3))
    wall = time.perf_counter() - t0
    times, thetas, czs, vols = map(np.asarray, (times, thetas, czs, vols))
    _, detached = main_cluster_points(sim)
    win = times > times[-1] - window_s + 1e-12 if len(times) else np.zeros(0, bool)
    th_mean = float(_nanmean(thetas[win])) if win.any() else math.nan
    cz_mean = float(np.mean(czs[win])) if win.any() else math.nan
    settle = settle_time(times, thetas, czs, th_mean, cz_mean, l0)
    return {"l0_mm": l0_mm, "theta_deg": theta_deg, "n": len(pos0), "status": sim.status()[0],
            "theta_fit_deg": th_mean, "theta_fit_std_deg": float(_nanstd(thetas[win])) if win.any()
            else math.nan, "cz_mm": cz_mean * 1e3, "settle_s": settle,
            "volume_ratio": float(_nanmean(vols[win])) if win.any() else math.nan,
            "detached": detached, "wall_s": wall, "steps": int(done),
            "times": times, "thetas": thetas, "cz": czs}


def table_rows(runs):
    head = ["l0 (mm)", "N", "θ (°)", "θ_fit (°)", "± (°)", "θ_fit − θ (°)", "centroid z (mm)",
            "settled by (s)", "V_cap / N l0³", "detached", "wall time (s)"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in runs:
        out.append("| " + " | ".join([
            f"{r['l0_mm']:g}", f"{r['n']}", f"{r['theta_deg']:g}", f"{r['theta_fit_deg']:.1f}",
            f"{r['theta_fit_std_deg']:.1f}", f"{r['theta_fit_deg'] - r['theta_deg']:+.1f}",
            f"{r['cz_mm']:.3f}", "–" if not math.isfinite(r["settle_s"]) else f"{r['settle_s']:.2f}",
            f"{r['volume_ratio']:.2f}", f"{r['detached']}", f"{r['wall_s']:.1f}"]) + " |")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--l0", type=float, nargs="+", default=[0.5, 0.4], help="mm")
    ap.add_argument("--theta", type=float, nargs="+", default=[60.0, 90.0, 120.0], help="deg")
    ap.add_argument("--t-end", type=float, default=0.5, help="s")
    ap.add_argument("--sample", type=float, default=0.01, help="s between cap fits")
    ap.add_argument("--window", type=float, default=0.2, help="s at the end averaged")
    ap.add_argument("--diameter", type=float, default=4.8, help="mm, the starting sphere")
    ap.add_argument("--g", type=float, default=9.8, help="m/s^2 (0: no gravity)")
    ap.add_argument("--k", type=float, default=None, help="Hattori's k (default 13.270 l0^2)")
    ap.add_argument("--start-cap", type=float, default=None,
                    help="deg: start from a lattice cap of this angle (default: the sphere)")
    ap.add_argument("--series", action="store_true", help="print theta_fit and centroid z vs time")
    ap.add_argument("--csv", default=None, help="write the table's numbers here")
    a = ap.parse_args(argv)
    try:
        P.check_range("--sample", a.sample, lo=0.0, lo_open=True, unit=" s")
        P.check_range("--window", a.window, lo=0.0, lo_open=True, unit=" s")
        P.check_range("--t-end", a.t_end, lo=a.sample, unit=" s")     # at least one cap fit
        a.window = min(a.window, a.t_end)     # a window past the run is the whole run: said below
        if a.csv is not None:
            from ..provenance import check_writable
            check_writable(a.csv)         # before the runs, not after them
        runs = []
        for l0 in a.l0:
            for th in a.theta:
                r = sessile_run(l0, th, a.t_end, a.sample, a.window, a.diameter, a.g, a.k,
                                 a.start_cap)
                runs.append(r)
                # a run too short to settle (settle time NaN) has fitted a drop still moving: say so
                settled = "" if math.isfinite(r["settle_s"]) else " (not settled: no equilibrium angle)"
                print(f"l0 = {l0:g} mm theta = {th:g}: theta_fit = {r['theta_fit_deg']:.1f} deg{settled}, "
                      f"run {r['status']}, {r['wall_s']:.1f} s", file=sys.stderr, flush=True)
                if a.series:
                    for t, thf, cz in zip(r["times"], r["thetas"], r["cz"], strict=True):
                        print(f"  t = {t:.3f} s  theta_fit = {thf:6.1f}  cz = {cz * 1e3:.4f} mm",
                              file=sys.stderr)
    except P.ParameterError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    start = "sphere" if a.start_cap is None else f"{a.start_cap:g} deg lattice cap"
    print(f"Sessile drops in 3D: D = {a.diameter:g} mm, {start} start, alpha = 0, g = {a.g:g} m/s^2, "
          f"k = {'13.270 l0^2' if a.k is None else a.k}, "
          f"{a.t_end:g} s, theta_fit the mean over the last {a.window:g} s")
    print("\n".join(table_rows(runs)))
    if any(not math.isfinite(r["settle_s"]) for r in runs):
        print("settled by –: no equilibrium angle, the run is too short for one (fewer than "
              f"{SETTLE_BLOCK} samples) or its fitted angle or centroid still moved in the last "
              f"{SETTLE_BLOCK} (a longer --t-end tells)")
    if a.csv:
        import pandas as pd
        pd.DataFrame([{k: v for k, v in r.items() if not isinstance(v, np.ndarray)} for r in runs]
                     ).to_csv(a.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
