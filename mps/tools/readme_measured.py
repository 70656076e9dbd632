"""The runs behind README "Measured": prints its tables as Markdown.

    python -m mps.tools.readme_measured [--jobs 2] [--only k,stabilisers,rest,cg_tol]

Sections (2 s droplet runs at alpha = 50 deg and default numerics unless stated):
  k            terminal velocity against k at l0 = 0.2, 0.5, 1.0 mm
  stabilisers  one switch changed at a time, l0 = 0.5 mm (k = 19) and 1.0 mm (k = 15)
  rest         a droplet on a horizontal wall (alpha = 0, 0.3 s): centroid speed
  cg_tol       the reference droplet at several CG tolerances, exact and perturbed starts
               (wall times are only comparable with nothing else running)
Runs go through mps.run_droplet (joblib for --jobs); nothing is written but stdout.
"""

import argparse
import math

import numpy as np
from joblib import Parallel, delayed

from mps.api import run_droplet
from mps.cli import reference_k
from mps.params import U_F_REFERENCE_M_S

STABILISERS = [
    ("defaults", {}),
    ("`--no-collision`", {"collision": False}),
    ("`--keep-negative-pressure`", {"clamp_negative_pressure": False}),
    ("`--relaxation 1`", {"relaxation": 1.0}),
    ("`--compressibility 0`", {"compressibility_1_pa": 0.0}),
    ("`--explicit-friction`", {"implicit_friction": False}),
    ("`--cg-tol 1e-8`", {"cg_tol": 1.0e-8}),
]
CG_TOLS = [1.0e-8, 1.0e-6, 1.0e-5, 1.0e-4]
CG_SEEDS = [0, 1, 2, 3]


def _one(kw):
    ds = run_droplet(**kw)
    out = {
        "u": float(ds.terminal_velocity), "drift": float(ds.terminal_drift),
        "detached": int(ds.n_detached_max), "n": int(ds.n_particles), "status": ds.attrs["status"],
        "wall": float(ds.wall_time_s), "its": float(ds.cg_iterations_mean),
        "t_div": float(ds.attrs["diverged_time_s"]),
        "cx_speed": abs(float(ds.cx[-1] - ds.cx[0])) / float(kw.get("t_end_s", 2.0)),
    }
    return out


def run_all(cases, jobs):
    return Parallel(n_jobs=jobs)(delayed(_one)(kw) for kw in cases)


def section_k(jobs):
    cases = [dict(l0_mm=0.2, k=k) for k in (10, 12, 14, 16, 20, 25, 30)]
    cases += [dict(l0_mm=l0, k=k) for l0 in (0.5, 1.0) for k in (10, 13, 15, 19, 25)]
    res = run_all(cases, jobs)
    print("| l0 (mm) | k | u (m/s) | drift (m/s²) | detached (max) |\n| --- | --- | --- | --- | --- |")
    for kw, r in zip(cases, res, strict=True):
        print(f"| {kw['l0_mm']} | {kw['k']} | {r['u']:.4f} | {r['drift']:+.3f} | {r['detached']} |")
    ref = [(kw["k"], r["u"]) for kw, r in zip(cases, res, strict=True) if kw["l0_mm"] == 0.2]
    for (k1, u1), (k2, u2) in zip(ref, ref[1:], strict=False):
        if (u1 - U_F_REFERENCE_M_S) * (u2 - U_F_REFERENCE_M_S) <= 0:
            u = U_F_REFERENCE_M_S
            kx = math.exp(math.log(k1) + (math.log(u) - math.log(u1)) * (math.log(k2) - math.log(k1))
                          / (math.log(u2) - math.log(u1)))
            print(f"\n{u:g} m/s at l0 = 0.2 mm: k = {kx:.2f} (log-log between k = {k1} and {k2})")


def section_stabilisers(jobs):
    cases = [dict(l0_mm=l0, k=k, **nu) for _name, nu in STABILISERS for l0, k in ((0.5, 19.0), (1.0, 15.0))]
    res = run_all(cases, jobs)
    print("| variant | u at l0 = 0.5 (m/s) | u at l0 = 1.0 (m/s) |\n| --- | --- | --- |")
    for i, (name, _nu) in enumerate(STABILISERS):
        cells = []
        for r in res[2 * i:2 * i + 2]:
            if r["status"] != "ok":
                cells.append(f"diverged at {r['t_div']:.2f} s")
            else:
                extra = f", {r['detached']} of {r['n']} detached" if r["detached"] else ""
                cells.append(f"{r['u']:.4f} (drift {r['drift']:+.2f}, CG {r['its']:.1f} it.{extra})")
        print(f"| {name} | {cells[0]} | {cells[1]} |")


def section_rest(jobs):
    cases = [dict(l0_mm=l0, k=k, angle_deg=0.0, t_end_s=0.3, sample_dt_s=0.01)
             for l0, k in ((0.5, 19.0), (0.8, 17.0), (1.0, 15.0), (2.127, 60.0))]
    res = run_all(cases, jobs)
    print("| l0 (mm) | centroid speed over 0.3 s (mm/s) | status |\n| --- | --- | --- |")
    for kw, r in zip(cases, res, strict=True):
        print(f"| {kw['l0_mm']} | {1e3 * r['cx_speed']:.1f} | {r['status']} |")


def section_cg_tol(jobs):
    ref_k = reference_k()  # the reference k of the study (results/tables/optimal_k.nc)
    cases = [dict(l0_mm=0.2, k=ref_k, cg_tol=tol, perturb_l0=0.02 if sd else 0.0, seed=sd)
             for tol in CG_TOLS for sd in CG_SEEDS]
    res = run_all(cases, jobs)
    print("| CG tolerance | u per start (m/s) | mean ± std (m/s) | CG it./solve | wall time (s) |\n"
          "| --- | --- | --- | --- | --- |")
    m = len(CG_SEEDS)
    for i, tol in enumerate(CG_TOLS):
        rr = res[m * i:m * (i + 1)]
        u = np.array([r["u"] for r in rr])
        print(f"| {tol:g} | {' / '.join(f'{x:.4f}' for x in u)} | {u.mean():.4f} ± {u.std(ddof=1):.4f} | "
              f"{np.mean([r['its'] for r in rr]):.1f} | {np.mean([r['wall'] for r in rr]):.1f} |")


SECTIONS = {"k": section_k, "stabilisers": section_stabilisers, "rest": section_rest,
            "cg_tol": section_cg_tol}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=2, help="parallel runs (default 2)")
    ap.add_argument("--only", default=",".join(SECTIONS), help="comma-separated sections")
    a = ap.parse_args(argv)
    unknown = [name for name in a.only.split(",") if name not in SECTIONS]
    if unknown:
        ap.error(f"--only {','.join(unknown)}: not a section (sections: {', '.join(SECTIONS)})")
    if not (a.jobs >= 1 or a.jobs == -1):
        ap.error(f"--jobs must be >= 1 (or -1, every core), got {a.jobs}")
    for name in a.only.split(","):
        print(f"\n## {name}\n", flush=True)
        SECTIONS[name](a.jobs)


if __name__ == "__main__":
    main()
