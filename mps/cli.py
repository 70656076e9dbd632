"""The `mps` command: constants, droplet, bench, profile."""

import argparse
import json
import math
import re
import shlex
import sys
import time
from pathlib import Path

from . import params as P
from ._version import __version__
from .errors import OutputError
from .params import DEFAULT_INLET, INLET_DROPLET_DIAMETER_MM, INLETS, ParameterError

# The study's archive: the reference k is the optimal k it found at the reference l0.
# a terminal velocity whose vx still changes by more than this across its window gets a note
TERMINAL_CHANGE_NOTE = 0.02
# ... or whose samples spread about their mean by more than this, over u: a droplet that
# swings between two shapes (measured: 0.015-0.08 for the Table 2 droplets at 50 deg, the
# bistable 0.8 mm one 0.08; 0.23 at l0 = 0.5 mm on a wall at 90 deg)
TERMINAL_SPREAD_NOTE = 0.10
OPTIMAL_K_TABLE = Path(__file__).resolve().parents[1] / "results" / "tables" / "optimal_k.nc"
REFERENCE_L0_MM = 0.2
_PH, _NU = P.Physics, P.Numerics


def reference_k(table=None, l0_mm=REFERENCE_L0_MM):
    """The optimal k at l0_mm from the study's optimal_k.nc (default: results/tables/ of
    this checkout, or $MPS_OPTIMAL_K_TABLE). Raises ParameterError, saying what to do,
    when the table or its l0 is missing."""
    import os

    import numpy as np
    import xarray as xr
    path = Path(table or os.environ.get("MPS_OPTIMAL_K_TABLE") or OPTIMAL_K_TABLE)
    if not path.exists():
        raise ParameterError(f"no reference k: {path} is missing (run the study, "
                             "set MPS_OPTIMAL_K_TABLE, or pass --k)")
    with xr.open_dataset(path) as ds:
        l0 = ds.l0_mm.values
        i = int(np.argmin(np.abs(l0 - l0_mm)))
        if not np.isclose(l0[i], l0_mm) or not np.isfinite(float(ds.k_opt[i])):
            raise ParameterError(f"no reference k: {path} has no k_opt at l0 = {l0_mm} mm (pass --k)")
        return float(ds.k_opt[i])


def _add_numerics(p):
    g = p.add_argument_group("numerics and stabilisers (defaults: paper Table 1 + README)")
    g.add_argument("--dt", type=float, default=_NU.dt_s, help="time step in s (default %(default)g)")
    g.add_argument("--theta", type=float, default=_PH.theta_deg,
                   help="contact angle in degrees, 0-180 (default %(default)g)")
    g.add_argument("--no-collision", action="store_true", help="switch off the collision model")
    g.add_argument("--collision-distance", type=float, default=None, metavar="L0",
                   help=f"the collision model acts on approaching pairs closer than this, in l0, "
                        f"0-1 (default {_NU.collision_distance:g}, the textbook's)")
    g.add_argument("--restitution", type=float, default=None,
                   help=f"the collision model's coefficient of restitution, in [0, 1] "
                        f"(default {_NU.restitution:g})")
    g.add_argument("--keep-negative-pressure", action="store_true",
                   help="do not set negative pressures to zero")
    g.add_argument("--compressibility", type=float, default=None,
                   help=f"PPE compressibility in 1/Pa, >= 0 (default {_NU.compressibility_1_pa:g})")
    g.add_argument("--relaxation", type=float, default=None,
                   help=f"factor on the PPE source term, in (0, 1] "
                        f"(default {_NU.relaxation}, the textbook value), at the reference step "
                        f"below")
    g.add_argument("--relaxation-reference-dt", type=float, default=None, metavar="S",
                   help=f"below this time step the relaxation is scaled by (dt / S)^2, so that a "
                        f"density error makes the same pressure at every smaller dt: give "
                        f"{P.TABLE1_DT_S:g} (Table 1's step) when running at a smaller --dt "
                        f"(default {_NU.relaxation_reference_dt_s:g}: the same factor at every "
                        f"dt, the paper's scheme; README 'Time step')")
    g.add_argument("--explicit-friction", action="store_true",
                   help="treat wall friction explicitly (default: implicit, stable for any k dt)")
    g.add_argument("--cg-tol", type=float, default=None,
                   help=f"CG tolerance on the SSOR-preconditioned residual, relative, in (0, 1) "
                        f"(default {_NU.cg_tol:g})")
    g.add_argument("--cg-per-body", action="store_true",
                   help="one CG a body (connected block of the Poisson matrix), each stopped on "
                        "its own residual, instead of one CG over all bodies at once; the same "
                        "numbers for a one-body droplet (README 'One CG a body')")
    g.add_argument("--deflation-min-rows", type=int, default=None, metavar="N",
                   help=f"rows of the largest body from which the CG is deflated (default "
                        f"{_NU.deflation_min_rows}; 0: never; README 'Deflation')")
    g.add_argument("--allow-unstable-dt", action="store_true",
                   help="run even when dt is past a derived stability limit")
    g.add_argument("--step-retries", type=int, default=None,
                   help=f"a step the divergence guard rejects is taken again as 2, 4, ... "
                        f"sub-steps, up to 2^N, N in 0-{P.MAX_STEP_RETRIES} "
                        f"(default {_NU.step_retries}; 0: stop, diverged)")
    _add_threads(g)


def _add_threads(g):
    g.add_argument("--threads", type=int, default=None, metavar="N",
                   help="threads of the step (default 1). Only runs of 3000 particles or more "
                        "(900 in 3D) use them; give a large run 2 on this 2-core host "
                        "(README 'Threads')")


def _add_run(p):
    """The arguments every simulation command shares."""
    p.add_argument("--l0", type=float, required=True, help="particle spacing in mm (> 0)")
    p.add_argument("--k", type=float, default=None,
                   help="roughness parameter k (>= 0); required with --k-model constant")
    p.add_argument("--k-model", choices=("constant", "size"), default="constant",
                   help="constant: one k for every particle (the paper's, default); size: each "
                        "particle's k from its cluster's size in the map --k-map (no --k; 2D "
                        "only: the map is calibrated on 2D droplets)")
    p.add_argument("--k-map", default=None, metavar="FILE",
                   help="calibration map k_opt(l0, D) for --k-model size (default: the archive's "
                        "results/tables/k_map.nc, made by `snakemake size_k`)")
    p.add_argument("--k-map-extrapolate", action="store_true",
                   help="with --k-model size: an l0 outside the map's range takes the k of its "
                        "nearest end (default: refused)")
    p.add_argument("--angle", type=float, default=P.ALPHA_REFERENCE_DEG,
                   help="slope angle in degrees, 0-90 (default %(default)g)")
    p.add_argument("--t-end", type=float, default=P.T_END_S, help="simulated time in s (default %(default)g)")


def _add_outputs(p, default_name, vtk_dt_s):
    p.add_argument("--out", default=None,
                   help=f"netCDF output (default {default_name}); its directory is made if "
                        f"missing, and checked writable before the run")
    p.add_argument("--vtk", default=None, metavar="DIR",
                   help="also write a ParaView series to DIR (binary .vtu frames, series.pvd)")
    p.add_argument("--vtk-dt", type=float, default=None, metavar="S",
                   help=f"interval of the --vtk frames in s, at least one step (default "
                        f"{vtk_dt_s:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _numerics(a):
    out = {}
    if a.no_collision:
        out["collision"] = False
    if a.collision_distance is not None:
        out["collision_distance"] = a.collision_distance
    if a.restitution is not None:
        out["restitution"] = a.restitution
    if a.keep_negative_pressure:
        out["clamp_negative_pressure"] = False
    if a.compressibility is not None:
        out["compressibility_1_pa"] = a.compressibility
    if a.relaxation is not None:
        out["relaxation"] = a.relaxation
    if a.relaxation_reference_dt is not None:
        out["relaxation_reference_dt_s"] = a.relaxation_reference_dt
    if a.explicit_friction:
        out["implicit_friction"] = False
    if a.cg_tol is not None:
        out["cg_tol"] = a.cg_tol
    if a.cg_per_body:
        out["cg_per_body"] = True
    if a.deflation_min_rows is not None:
        out["deflation_min_rows"] = a.deflation_min_rows
    if a.allow_unstable_dt:
        out["check_dt"] = False
    if a.step_retries is not None:
        out["step_retries"] = a.step_retries
    if a.threads is not None:
        out["threads"] = a.threads
        _note_threads(a.threads)
    if 0 < a.dt < P.TABLE1_DT_S and out.get("relaxation_reference_dt_s", _NU.relaxation_reference_dt_s) == 0:
        print(f"note: at --dt {a.dt:g} < {P.TABLE1_DT_S:g} s the Poisson relaxation per step makes "
              f"the pressure of a density error grow as 1/dt^2 (droplets can shed particles); "
              f"--relaxation-reference-dt {P.TABLE1_DT_S:g} keeps Table 1's (README 'Time step')",
              file=sys.stderr)
    return out


def _note_threads(threads):
    """A note (not an error: a run file may be made for another machine) when more threads
    are asked for than this machine has cores."""
    import os
    cores = os.cpu_count() or 1
    if threads > cores:
        print(f"note: --threads {threads} on a machine of {cores} cores: the threads share them, "
              f"and a run is slower than on {cores} (README 'Threads')", file=sys.stderr)


def _vtk_dt(a):
    """--vtk-dt as run_droplet's / run_flow's vtk_dt_s; refused without --vtk (it would be
    ignored)."""
    if a.vtk_dt is None:
        return {}
    if a.vtk is None:
        raise ParameterError("--vtk-dt is the interval of the --vtk frames: give --vtk DIR with it")
    return {"vtk_dt_s": a.vtk_dt}


def _progress_flag(a):
    return False if a.no_progress else "auto"


def cmd_constants(a):
    from .api import constants
    c = constants(l0_mm=a.l0, dim=a.dim)   # ParameterError (exit 2) for a dim other than 2, 3
    if a.json:
        print(json.dumps(c, indent=2))
        return 0
    if a.dim == 2:
        head, unit, paper = "", "m^3", "paper 13.63"
    else:
        head, unit, paper = f"{a.dim}D ", "m^2", f"d = {a.dim} in eq. 18"
    print(f"MPS {head}constants at l0 = {a.l0:g} mm (re = {c['re']} l0, gradient re = {c['re_grad']} l0)")
    print(f"  n0(re={c['re']:g})            = {c['n0']:.4f}")
    print(f"  n0(re={c['re_grad']:g})            = {c['n0_grad']:.4f}")
    print(f"  lambda0(re={c['re']:g})       = {c['lambda0_l0sq']:.4f} l0^2")
    print(f"  S (potential cut sum) = {c['lattice_sum_S_l0cube']:.4f} l0^3")
    cu = unit.replace("^", "")
    print(f"  C_ff                  = {c['c_ff_n_' + cu]:.6g} N/{unit}   "
          f"C_fs = {c['c_fs_n_' + cu]:.6g} N/{unit}")
    print(f"  resting distance r_w  = {c['resting_distance_l0']:g} l0,  Z(r_w) = {c['wall_z_rest']:.4f}")
    print(f"  Mode C, eq. 18-19     : k = {c['mode_c_coefficient']:.3f} l0^2 (l0 in mm; {paper})")
    return 0


def _k_label(a):
    return "size" if a.k_model == "size" else _exact(a.k, "g")


def _check_k(a):
    if a.k_model == "constant" and a.k is None:
        raise ParameterError("--k is required with --k-model constant")
    if a.k_model == "size" and a.k is not None:
        raise ParameterError("--k-model size takes each particle's k from --k-map: drop --k")
    if a.k_model == "constant" and a.k_map is not None:
        raise ParameterError("--k-map is the size model's map: give --k-model size with it")
    if a.k_model == "constant" and a.k_map_extrapolate:
        raise ParameterError("--k-map-extrapolate is the size model's: give --k-model size with it")


def _check_outputs(a, out):
    """--out and --vtk writable before the run (provenance.check_writable)."""
    from .provenance import check_writable
    check_writable(out)
    if a.vtk is not None:
        check_writable(a.vtk, "directory")


# options that do not change a run's numbers, or are in the default name already
# (the angle is in the droplet's stem, not in the flow's: a flow names it as any other option)
_NOT_IN_NAME = {"out", "vtk", "vtk_dt", "progress", "no_progress", "threads", "command", "func",
                "command_line", "changed", "l0", "k", "inflow", "k_model"}


def _exact(value, fmt):
    """value in fmt when that reads back as the same float, else its shortest exact form:
    l0 = 0.5 and 0.5004 had both been named 0.500, k = 19 and 19.000001 both 19."""
    text = format(value, fmt)
    return text if float(text) == value else repr(float(value))


def _map_label(path):
    """A k map in a name: its stem and the first 8 hex digits of its contents' sha256 (two
    maps named k_map.nc in two directories had given one name)."""
    import hashlib
    try:
        digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:8]
    except OSError:
        return Path(str(path)).stem
    return f"{Path(str(path)).stem}-{digest}"


def _changed_options(ap, a):
    """{dest: value} of the subcommand's options given other than their defaults."""
    sub = next(act for act in ap._actions if isinstance(act, argparse._SubParsersAction)).choices[a.command]
    return {act.dest: getattr(a, act.dest) for act in sub._actions
            if act.dest != "help" and hasattr(a, act.dest) and getattr(a, act.dest) != act.default}


def _name_part(dest, value):
    if isinstance(value, bool):
        return f"_{dest}={'true' if value else 'false'}"
    if isinstance(value, float):
        return f"_{dest}={_exact(value, 'g')}"
    return f"_{dest}={_map_label(value) if dest == 'k_map' else value}"


def _default_name(a, stem, in_stem=()):
    """The default output name: stem, then every option that changes the numbers and differs
    from its default (two runs with another --seed, --perturb or --t-end had written one file,
    the second over the first); in_stem: options the stem names already."""
    skip = _NOT_IN_NAME | set(in_stem)
    extra = "".join(_name_part(dest, v) for dest, v in sorted(a.changed.items()) if dest not in skip)
    return f"{stem}{extra}.nc"


def _default_out(a):
    return _default_name(a, f"droplet_l0_mm={_exact(a.l0, '.3f')}_k={_k_label(a)}"
                            f"_angle_deg={_exact(a.angle, 'g')}", ("angle",))


def cmd_droplet(a):
    from .api import run_droplet
    from .provenance import write_netcdf
    numerics = _numerics(a)
    _check_k(a)
    if "seed" in a.changed and a.perturb == 0.0:
        print(f"note: --seed {a.seed} without --perturb: the start is the exact layout, the same "
              f"for every seed (the seed draws the perturbation)", file=sys.stderr)
    # run_droplet validates every input before any work; the file is written only at the end
    out = a.out if a.out is not None else _default_out(a)
    _check_outputs(a, out)
    ds = run_droplet(a.l0, a.k, a.angle, t_end_s=a.t_end, dt_s=a.dt, theta_deg=a.theta,
                     sample_dt_s=_sample_dt(a), terminal_window_s=a.window,
                     progress=_progress_flag(a), vtk_dir=a.vtk, **_vtk_dt(a), perturb_l0=a.perturb,
                     seed=a.seed, diameter_mm=a.diameter_mm, k_model=a.k_model, k_map=a.k_map,
                     k_map_extrapolate=a.k_map_extrapolate,
                     dim=a.dim, **numerics)
    ds.attrs["command"] = a.command_line
    write_netcdf(ds, out)
    w = ds.terminal_velocity.attrs
    if ds.attrs["status"] != "ok":
        # no window to speak of: the run stopped before its end (its window, t_end - w to the
        # stop, had read "1.5-0.0005 s")
        window_text = f"the run stopped at t = {w['window_end_s']:g} s"
    else:
        # the samples of (start, end]: datasets.terminal_velocity
        window_text = f"mean over t in ({w['window_start_s']:g}, {w['window_end_s']:g}] s"
    if "no_value_note" in w:
        from .datasets import NO_VALUE_REMEDY
        print(f"note: {w['no_value_note']}".replace(NO_VALUE_REMEDY,
                                                      "a longer --t-end or a shorter --sample-dt"),
              file=sys.stderr)
    for key in ("k_map_note", "lattice_volume_note"):
        if key in ds.attrs:
            print(f"note: {ds.attrs[key]}", file=sys.stderr)
    k_text = (f"size (main cluster {float(ds.k_main_cluster):.4g})" if a.k_model == "size"
              else f"{a.k:g}")
    print(f"droplet{'' if a.dim == 2 else f' {a.dim}D'} D={a.diameter_mm:g}mm l0={a.l0:g}mm "
          f"N={int(ds.n_particles)} k={k_text} "
          f"angle={a.angle:g}deg: "
          f"terminal velocity {float(ds.terminal_velocity):.4f} m/s "
          f"({window_text}, drift "
          f"{float(ds.terminal_drift):+.3g} m/s^2), detached max {int(ds.n_detached_max)}, "
          f"contact {float(ds.contact_fraction_terminal):.2f}, status {ds.attrs['status']}, "
          f"{int(ds.steps)} steps in {float(ds.wall_time_s):.3g} s -> {out}")
    change = float(ds.terminal_velocity.attrs.get("change_over_window", math.nan))
    if abs(change) > TERMINAL_CHANGE_NOTE:
        why = ds.terminal_velocity.attrs.get("window_note")
        print(f"note: not yet terminal: vx changes by {100 * change:+.1f} % across the window "
              f"(drift x window / u){f'; {why}' if why else ''}: a longer --t-end tells",
              file=sys.stderr)
    spread = float(ds.terminal_velocity.attrs.get("spread_over_window", math.nan))
    if spread > TERMINAL_SPREAD_NOTE:
        print(f"note: unsteady: vx spreads by {100 * spread:.0f} % of its mean across the window "
              f"(standard deviation / u; the droplet changes shape as it slides): its mean depends "
              f"on the window, read the time series (variable vx)", file=sys.stderr)
    if "breakup_note" in w:
        print(f"note: {w['breakup_note']}", file=sys.stderr)
    return 0 if ds.attrs["status"] == "ok" else 3


def cmd_flow(a):
    from .api import run_flow
    from .provenance import write_netcdf
    numerics = _numerics(a)
    _check_k(a)
    stem = (f"flow_l0_mm={_exact(a.l0, '.3f')}_k={_k_label(a)}_inflow_mm2_s={_exact(a.inflow, 'g')}"
            f"_seed={a.seed}")
    out = a.out if a.out is not None else _default_name(a, stem, ("seed",))
    _check_outputs(a, out)
    if a.inlet_diameter_mm is not None and a.inlet != "droplet":
        raise ParameterError(f"--inlet-diameter-mm is the droplet inlet's: give --inlet droplet "
                             f"with it (the inlet is {a.inlet})")
    ds = run_flow(a.l0, a.k, a.inflow, a.seed, angle_deg=a.angle, t_end_s=a.t_end,
                  line_mm=a.line_mm, dt_s=a.dt, theta_deg=a.theta, n_ports=a.ports,
                  clearance_l0=a.clearance, inlet_velocity_m_s=a.inlet_velocity,
                  inlet=a.inlet, inlet_droplet_diameter_mm=a.inlet_diameter_mm,
                  progress=_progress_flag(a), vtk_dir=a.vtk, **_vtk_dt(a), k_model=a.k_model, k_map=a.k_map,
                     k_map_extrapolate=a.k_map_extrapolate,
                  **numerics)
    ds.attrs["command"] = a.command_line
    write_netcdf(ds, out)
    if int(ds.line_count) > 0:
        line = (f"line velocity {float(ds.line_vx_mean):.4f} +- {float(ds.line_vx_std):.4f} m/s over "
                f"N_m={int(ds.line_count)} crossings")
    else:  # not an error: the water had not reached the line by t_end
        line = f"no particle crossed the line at {a.line_mm:g} mm by {a.t_end:g} s (N_m=0)"
    print(f"flow l0={a.l0:g}mm k={_k_label(a)} Q={a.inflow:g}mm2/s seed={a.seed}: {line}; "
          f"created {int(ds.created)} "
          f"(delivered {float(ds.delivered_inflow_mm2_s):.1f} mm2/s), alive {int(ds.alive)}, "
          f"removed {int(ds.removed_end) + int(ds.removed_out)}, ejections {int(ds.ejections)}"
          f"{_where_ejected(ds)}, "
          f"status {ds.attrs['status']}, inlet {ds.attrs.get('inlet_state', 'ok')}, "
          f"{float(ds.wall_time_s):.1f} s -> {out}")
    return 0 if ds.attrs["status"] == "ok" else 3


def _where_ejected(ds):
    """' (x = A-B mm down the slope, median M)' for a flow that ejected particles, else ''."""
    lo = ds.attrs.get("inlet_ejection_x_min_mm", float("nan"))
    if int(ds.ejections) == 0 or not math.isfinite(lo):
        return ""
    med = ds.attrs["inlet_ejection_x_median_mm"]
    return f" (from {lo:.0f} mm down the slope, median {med:.0f} mm)"


def cmd_stability(a):
    from .stability import run_suite, suite_dataset
    from .study.archive import write_table
    P.check_count("jobs", a.jobs, 1)
    from .provenance import check_writable
    check_writable(a.out)                  # before the suite's minutes, not after them
    rows = run_suite(quick=not a.all, n_jobs=a.jobs)
    ds, _df = suite_dataset(rows)
    out = Path(a.out)
    write_table(ds, out)
    for r in rows:
        flag = "as expected" if r["as_expected"] else "UNEXPECTED"
        print(f"{r['name']:<62} {r['status'][:44]:<44} {flag}")
    bad = sum(not r["as_expected"] for r in rows)
    print(f"{len(rows)} cases, {bad} unexpected -> {out} (+ .csv, .csv.json)")
    return 0 if bad == 0 else 4


def _compile_warmup():
    """Load (or compile) the solver on a tiny case; returns seconds taken."""
    from .api import run_droplet
    t0 = time.perf_counter()
    run_droplet(2.127, 1.0, t_end_s=2.0e-3, sample_dt_s=1.0e-3)
    return time.perf_counter() - t0


PROFILE_WARMUP_STEPS = 2000   # mps profile --warmup


def _profile_overhead_problem(a):
    """mps profile --size-k-overhead / --flow-overhead time the droplet at --l0 and --k over
    --steps, and nothing else: an option of the phase profile given with them (it had been
    ignored, --lone timed a droplet) is named, or the two modes together. None if fine."""
    modes = [m for m, on in (("--size-k-overhead", a.size_k_overhead), ("--flow-overhead", a.flow_overhead))
             if on]
    if len(modes) == 2:
        return "--size-k-overhead and --flow-overhead are two measurements: give one at a time"
    if not modes:
        return None
    ignored = [opt for opt, value, default in (
        ("--lone", a.lone, False), ("--angle", a.angle, P.ALPHA_REFERENCE_DEG),
        ("--warmup", a.warmup, PROFILE_WARMUP_STEPS), ("--dt", a.dt, None), ("--threads", a.threads, None),
        ("--deflation-min-rows", a.deflation_min_rows, None)) if value != default]
    if ignored:
        them = "it" if len(ignored) == 1 else "them"
        return (f"{modes[0]} times the droplet at --l0 with --k over --steps only: "
                f"{', '.join(ignored)} would have no effect there (drop {them}, "
                f"or profile the phases without {modes[0]})")
    return None


def _check_timing_args(a, counts):
    """bench / profile: the droplet's l0, angle, k and dt checked as `mps droplet` checks them,
    and the step and repeat counts (name, smallest value), before anything is compiled."""
    from .api import make_params
    for name, lo in counts:
        P.check_count(name, getattr(a, name), lo)
    dt = getattr(a, "dt", None)
    P.validate(make_params(a.l0, 0.0 if a.k is None else a.k, a.angle, dim=getattr(a, "dim", 2),
                           **({} if dt is None else {"dt_s": dt})))


def _sample_dt(a):
    """--sample-dt, by default the study's interval or, for a run shorter than that, t_end."""
    return min(P.SAMPLE_DT_S, a.t_end) if a.sample_dt is None else a.sample_dt


def _k_or_reference(a):
    return reference_k(l0_mm=a.l0) if a.k is None else a.k


def cmd_bench_scaling(a):
    import numpy as np

    from .profiling import thread_scaling
    threads = a.threads or 2
    if a.k is None:    # a scaling state is about cost: the reference k where l0 has no optimal k
        try:
            a.k = reference_k(l0_mm=a.l0)
        except ParameterError:
            a.k = reference_k()
    if a.flow_inflow is not None:
        print(f"the flow at l0 = {a.l0:g} mm, {a.flow_inflow:g} mm2/s: running {a.flow_warm:g} s "
              "serially for the state to time", file=sys.stderr, flush=True)
    n, times, iters, phases = thread_scaling(a.l0, a.k, a.dt, steps=a.steps, repeats=a.repeats,
                                     threads=threads, dim=a.dim, inflow_mm2_s=a.flow_inflow,
                                     flow_warm_s=a.flow_warm, cg_per_body=a.cg_per_body)
    from .timestep import PHASES
    two = np.array(times[f"threaded_{threads}"])
    # pair by pair (runs alternated), their median, and the fastest run against the fastest
    ratios = {ref: {"pairs": [float(x) for x in np.array(times[ref]) / two],
                    "median": float(np.median(np.array(times[ref]) / two)),
                    "best_against_best": float(min(times[ref]) / two.min())}
              for ref in ("serial", "threaded_1")}
    if a.json:
        res = {
            "l0_mm": a.l0, "k": a.k, "dt_s": a.dt, "dim": a.dim, "flow_inflow_mm2_s": a.flow_inflow,
            "cg_per_body": bool(a.cg_per_body), "n_particles": n, "steps_per_run": a.steps,
            "threads": threads,
            "modes": {mode: {"ms_per_step_runs": [1e3 * t for t in ts],
                             "ms_per_step_median": 1e3 * float(np.median(ts)),
                             "particle_steps_per_s_median": n / float(np.median(ts)),
                             "cg_iterations_per_solve": float(iters[mode]),
                             "phase_us_per_step_median": {
                                 name: 1e6 * float(np.median([t[k] for t in phases[mode]]))
                                 for k, name in enumerate(PHASES)}}
                      for mode, ts in times.items()},
            "ratios": {f"{ref}/threaded_{threads}": r for ref, r in ratios.items()},
        }
        print(json.dumps(res, indent=2))
        return 0
    for mode, ts in times.items():
        med = float(np.median(ts))
        # the best run too: on a shared host the median carries the neighbours' load
        print(f"{mode:<12} N={n}: median {1e3 * med:.2f} ms/step, {n / med / 1e6:.3f} M particle-steps/s "
              f"(runs {', '.join(f'{1e3 * t:.1f}' for t in ts)} ms; best {1e3 * min(ts):.2f}), "
              f"CG {iters[mode]:.1f} it/solve")
    for ref, r in ratios.items():
        print(f"{ref} / threaded_{threads}, pair by pair: {', '.join(f'{x:.2f}' for x in r['pairs'])}; "
              f"median {r['median']:.2f}; best against best {r['best_against_best']:.2f}")
    print("phase (us/step, median of the runs)" + "".join(f"{m:>14}" for m in phases))
    for k, name in enumerate(PHASES):
        print(f"{name:<34}" + "".join(f"{1e6 * np.median([t[k] for t in ph]):14.1f}"
                                      for ph in phases.values()))
    return 0


def cmd_bench(a):
    _check_timing_args(a, (("steps", 1), ("repeats", 1)) if a.scaling else ())
    if a.flow_inflow is not None:
        from .scenes.flow import validate_flow
        if not a.scaling:
            raise ParameterError("--flow-inflow times a flow with --scaling only")
        validate_flow(a.l0, a.flow_inflow, 500.0, 4, 1.0, max(2.0, a.flow_warm + 0.2))
        if not (math.isfinite(a.flow_warm) and 0.0 < a.flow_warm <= 10.0):
            raise ParameterError(f"--flow-warm = {a.flow_warm!r} s is outside its valid range (0, 10] s")
    if a.dt is not None and not a.scaling:
        raise ParameterError("--dt is the time step of --scaling only (the reference droplet "
                             "runs at Table 1's step)")
    if not a.scaling:
        ignored = [f"--{name.replace('_', '-')}" for name in ("steps", "repeats", "flow_warm")
                   if name in a.changed]
        if ignored:
            raise ParameterError(f"{', '.join(ignored)}: --scaling's only (the plain bench runs "
                                 f"the droplet for --t-end)")
    if a.threads is not None:
        _note_threads(a.threads)
    if a.scaling:
        a.dt = _NU.dt_s if a.dt is None else a.dt
        if a.threads is not None and a.threads < 2:
            # the threaded step on 1 thread is always one of the modes: N is the second count
            raise ParameterError(f"--threads = {a.threads} is outside its valid range with --scaling, "
                                 ">= 2 (1 thread is always one of its modes)")
        return cmd_bench_scaling(a)
    if a.dim != 2:
        raise ParameterError(f"dim = {a.dim}: mps bench times the 2D droplet; --dim is for "
                             "--scaling (or time `mps droplet --dim 3`)")
    from .api import run_droplet
    a.k = _k_or_reference(a)
    compile_s = _compile_warmup()
    numerics = {} if a.cg_tol is None else {"cg_tol": a.cg_tol}
    if a.threads is not None:
        numerics["threads"] = a.threads
    if a.cg_per_body:
        numerics["cg_per_body"] = True
    ds = run_droplet(a.l0, a.k, a.angle, t_end_s=a.t_end, progress=_progress_flag(a), **numerics)
    n, steps, wall = int(ds.n_particles), int(ds.steps), float(ds.wall_time_s)
    res = {
        "l0_mm": a.l0, "k": a.k, "angle_deg": a.angle, "t_end_s": a.t_end,
        "n_particles": n, "steps": steps, "wall_time_s": wall,
        "particle_steps_per_s": n * steps / wall, "ms_per_step": 1e3 * wall / steps,
        "compile_or_load_s": compile_s, "cg_iterations_mean": float(ds.cg_iterations_mean),
        "terminal_velocity_m_s": float(ds.terminal_velocity), "status": ds.attrs["status"],
        "projected_2s_wall_time_s": wall * (2.0 / a.t_end),
        "threads": int(ds.attrs["param_threads"]), "threaded_steps": int(ds.attrs["stat_threaded_steps"]),
    }
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"bench: droplet l0={a.l0:g}mm N={n} k={a.k:g}, {steps} steps in {wall:.2f} s: "
              f"{res['particle_steps_per_s'] / 1e6:.3f} M particle-steps/s, "
              f"{res['ms_per_step']:.3f} ms/step, CG {res['cg_iterations_mean']:.1f} it/solve; "
              f"compile/load {compile_s:.1f} s (apart); 2 s run projected "
              f"{res['projected_2s_wall_time_s']:.1f} s")
    return 0


def cmd_profile(a):
    from .api import make_params
    from .profiling import profile_run
    from .scenes.droplet import droplet_positions
    from .simulation import Simulation
    from .wall import flat_wall
    _check_timing_args(a, (("steps", 1), ("warmup", 0)))
    problem = _profile_overhead_problem(a)
    if problem:
        raise P.ParameterError(problem)
    a.k = _k_or_reference(a)
    _compile_warmup()
    if a.size_k_overhead:
        from .profiling import size_k_overhead
        c_us, s_us, per_step, rebuild_us = size_k_overhead(a.l0, a.k, a.steps)
        print(f"droplet l0={a.l0:g}mm k={a.k:g}: {c_us:.1f} us/step with the constant k, {s_us:.1f} "
              f"us/step with the size model (same k for every size, same steps): the size-aware k "
              f"costs {s_us - c_us:+.1f} us/step ({100 * (s_us - c_us) / c_us:+.1f} %); neighbour "
              f"rebuilds {per_step:.3f} per step")
        print(f"one relabelling and lookup, timed alone: {rebuild_us:.2f} us; x {per_step:.3f} rebuilds "
              f"per step = {rebuild_us * per_step:.2f} us/step ({100 * rebuild_us * per_step / c_us:.2f} % "
              f"of the constant-k step)")
        return 0
    if a.flow_overhead:
        from .profiling import flow_machinery_overhead
        d_us, f_us = flow_machinery_overhead(a.l0, a.k, a.steps)
        print(f"droplet l0={a.l0:g}mm: {d_us:.1f} us/step in the droplet loop, {f_us:.1f} us/step "
              f"in the flow loop (empty schedule): the flow machinery costs {f_us - d_us:+.1f} "
              f"us/step ({100 * (f_us - d_us) / d_us:+.1f} %), which a droplet run does not pay")
        return 0
    p = make_params(a.l0, a.k, a.angle, **({} if a.dt is None else {"dt_s": a.dt}),
                    **({} if a.threads is None else {"threads": a.threads}),
                    **({} if a.deflation_min_rows is None else {"deflation_min_rows": a.deflation_min_rows}))
    if a.deflation_min_rows is not None:
        P.check_count("--deflation-min-rows", a.deflation_min_rows, 0, " (0: never)")
    positions = [[0.0, p.l0_m]] if a.lone else droplet_positions(p.l0_m)
    sim = Simulation(p, positions, flat_wall(-0.1, 25.0))
    from .clock import constant_rate
    if constant_rate() is False:
        print("warning: this CPU's cycle counter may not run at a constant rate; "
              "the phase times below may be off", file=sys.stderr)
    rows, total, loop = profile_run(sim, a.steps, warmup_steps=a.warmup)
    print(f"profile: droplet l0={a.l0:g}mm N={sim.n} k={a.k:g}, {a.steps} steps after "
          f"{a.warmup} warm-up steps; loop {loop:.3f} s ({1e3 * loop / a.steps:.3f} ms/step)")
    for name, sec, us, pct in rows:
        print(f"  {name:<19} {sec:8.3f} s {us:9.1f} us/step {pct:5.1f} %")
    st = sim.stats()
    print(f"  CG solves {st['cg_solves']} ({st['cg_iterations_mean']:.1f} it/solve), "
          f"neighbour rebuilds {st['neighbour_rebuilds']} of {st['steps']} steps, "
          f"threaded steps {st['threaded_steps']} (threads {st['threads']}); counts over the "
          f"warm-up and the timed steps")
    return 0


def build_parser():
    ap = argparse.ArgumentParser(
        prog="mps",
        description="MPS simulation of droplets and water flow on walls (Kushiya et al.). "
                    "Units: l0 in mm, angles in degrees, times in s.",
        epilog="exit codes: 0 done; 1 an output could not be written (nothing of it left); "
               "2 bad input (nothing written); 3 the run diverged (its file says why); 4 mps "
               "stability: a case not as expected; 130 interrupted (nothing written). "
               "`mps COMMAND --help` for each command.")
    ap.add_argument("--version", action="version", version=f"mps {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    c = sub.add_parser("constants", help="lattice and wall constants, eq. 19 coefficient",
                       description="Print n0, lambda0, S, C_ff, C_fs, the wall table at the "
                                   "resting distance and the Mode C coefficient of eq. 18-19, "
                                   "all computed from the solver's own constants. JSON keys: "
                                   "see README 'mps constants'.")
    c.add_argument("--l0", type=float, default=1.0, help="particle spacing in mm (default 1)")
    c.add_argument("--json", action="store_true", help="print JSON")
    c.add_argument("--dim", type=int, default=2,
                   help="dimension: 2 (default, the paper) or 3 (simple cubic lattice, plane "
                        "wall, docs/design.md §5); JSON keys in 3D: see README 'Three dimensions'")
    c.set_defaults(func=cmd_constants)

    d = sub.add_parser("droplet", help="simulate one droplet sliding down the wall",
                       description="A droplet (default 4.8 mm, paper 3, Table 2) released at "
                                   "rest on a wall tilted by ANGLE; writes a netCDF file with its "
                                   "time series and terminal velocity.")
    _add_run(d)
    d.add_argument("--diameter-mm", type=float, default=P.DROPLET_DIAMETER_MM, metavar="D",
                   help="droplet diameter in mm: N = round(pi D^2 / (4 l0^2)) lattice sites nearest "
                        "its centre (default %(default)g, Table 2's counts; 3D: a sphere, "
                        "N = round(pi D^3 / (6 l0^3)))")
    d.add_argument("--dim", type=int, default=2,
                   help="dimension: 2 (default, the paper) or 3 (a sphere on the plane z = 0, "
                        "docs/design.md §5; --threads as in 2D)")
    d.add_argument("--sample-dt", type=float, default=None,
                   help=f"sampling interval in s (default {P.SAMPLE_DT_S:g}, or T_END if that is shorter)")
    d.add_argument("--window", type=float, default=P.TERMINAL_WINDOW_S,
                   help="terminal-velocity window at the end of the run, s, > 0 (default "
                        "%(default)g; at most half of T_END is used)")
    _add_outputs(d, "droplet_l0_mm=..._k=..._angle_deg=....nc", P.VTK_DT_DROPLET_S)
    d.add_argument("--perturb", type=float, default=0.0, metavar="L0S",
                   help="displace every start position by up to this many l0 in x and y, "
                        "uniformly at random, 0-0.3 (default 0: the exact layout)")
    d.add_argument("--seed", type=int, default=0,
                   help="seed of the start perturbation, 0 .. 2^63-1 (default 0)")
    _add_numerics(d)
    d.set_defaults(func=cmd_droplet)

    f = sub.add_parser("flow", help="simulate water flow from inflow ports down the wall",
                       description="Particles created at inflow ports at the top of the slope "
                                   "(paper 4, Table 3); a measurement line LINE_MM down the "
                                   "slope records every crossing. Writes a netCDF file.")
    _add_run(f)
    f.add_argument("--inflow", type=float, required=True, help="inflow Q in mm^2/s, (0, 10000]")
    f.add_argument("--seed", type=int, default=0,
                   help="seed of the random port schedule, 0 .. 2^63-1 (default 0; the study "
                   "runs 10 seeds per case)")
    f.add_argument("--line-mm", type=float, default=P.FLOW_LINE_MM,
                   help="distance of the measurement line down the slope, mm, past the inlet "
                        "and at most 10000 (default %(default)g)")
    f.add_argument("--ports", type=int, default=P.FLOW_PORTS,
                   help="inflow ports in the inlet column, drawn at random, 1-64 (default "
                   "%(default)d; column and rest inlets only); the column inlet adds overflow "
                   "ports above them, used only when every drawn port is blocked, until the "
                   "column carries twice Q at the creation speed")
    f.add_argument("--clearance", type=float, default=P.FLOW_CLEARANCE_L0,
                   help="no creation closer than this to a particle, in l0, 0.5-3 (default "
                        "%(default)g)")
    f.add_argument("--inlet", choices=INLETS, default=DEFAULT_INLET,
                   help="inlet family (default %(default)s): column = single particles at "
                        "random ports of a column, moving at 0.47 m/s; rest = the same created at "
                        "rest; film = a column of round(Nusselt thickness / l0) particles moving "
                        "at Q / (layers l0); droplet = whole droplets of --inlet-diameter-mm on "
                        "the wall moving at 0.47 m/s, at random intervals of mean N l0^2 / Q")
    f.add_argument("--inlet-diameter-mm", type=float, default=None,
                   help="diameter of the droplet inlet's droplets, mm, at least one particle "
                        f"(--inlet droplet only; default {INLET_DROPLET_DIAMETER_MM:g})")
    f.add_argument("--inlet-velocity", type=float, default=None,
                   help="initial down-slope velocity of created particles, m/s, 0-5 (default: the "
                        "inlet's own: column and droplet 0.47, rest 0, film Q / (layers l0))")
    _add_outputs(f, "flow_l0_mm=..._seed=....nc", P.VTK_DT_FLOW_S)
    _add_numerics(f)
    f.set_defaults(func=cmd_flow)

    b = sub.add_parser("bench", help="time the reference droplet (l0 = 0.2 mm, 452 particles)",
                       description="Times the reference droplet and prints particle-steps per "
                                   "second; compile (or cache load) time is measured apart.")
    b.add_argument("--l0", type=float, default=REFERENCE_L0_MM,
                   help="particle spacing in mm (default %(default)g, the reference droplet)")
    b.add_argument("--k", type=float, default=None,
                   help="default: the optimal k at --l0 in results/tables/optimal_k.nc (with "
                        "--scaling, the reference l0's k where --l0 has none)")
    b.add_argument("--angle", type=float, default=P.ALPHA_REFERENCE_DEG,
                   help="slope angle in degrees (default %(default)g)")
    b.add_argument("--t-end", type=float, default=P.T_END_S, help="simulated time in s (default %(default)g)")
    b.add_argument("--cg-tol", type=float, default=None,
                   help="CG tolerance (default: the solver's, 1e-6)")
    b.add_argument("--cg-per-body", action="store_true",
                   help="one CG a body (README 'One CG a body'); with --scaling too")
    b.add_argument("--json", action="store_true", help="print the result as JSON")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_threads(b)
    b.add_argument("--scaling", action="store_true",
                   help="time one state of the droplet by the serial step and the threaded step on "
                        "1 and on --threads (default 2) threads, in turn (README 'Threads'); "
                        "e.g. --scaling --l0 0.0425 --dt 5e-6 for 10^4 particles. On a shared "
                        "host the threaded runs vary most: read the pairs, and ask the host first "
                        "(python -m mps.tools.host_scaling)")
    b.add_argument("--dt", type=float, default=None,
                   help=f"time step with --scaling (default {_NU.dt_s:g})")
    b.add_argument("--steps", type=int, default=20,
                   help="timed steps per run with --scaling (default %(default)d)")
    b.add_argument("--dim", type=int, default=2,
                   help="with --scaling: 2 (default, the 2D droplet) or 3 (the 3D sphere droplet)")
    b.add_argument("--repeats", type=int, default=4,
                   help="runs of each with --scaling (default %(default)d), alternated")
    b.add_argument("--flow-inflow", type=float, default=None, metavar="Q",
                   help="with --scaling: time a water flow (inflow Q in mm2/s, default inlet, seed 0, "
                        "line at 500 mm) instead of a droplet, e.g. --l0 0.2 --flow-inflow 333 "
                        "for the reference flow (about 8,300 particles after 1 s)")
    b.add_argument("--flow-warm", type=float, default=1.0, metavar="T",
                   help="with --flow-inflow: simulated seconds run serially before the timing "
                        "(default %(default)g)")
    b.set_defaults(func=cmd_bench)

    st = sub.add_parser("stability", help="run the suite of hard cases, write a table",
                        description="Hard cases (N = 1, 2; large k dt; alpha = 0 and 90 deg; "
                                    "contact angles 60/120; dt at and past the derived limits; "
                                    "stabilisers off): does each run, does the solver stop with "
                                    "a reason, is nothing lost. Writes netCDF and CSV.")
    st.add_argument("--out", default="results/tables/stability.nc",
                    help="netCDF table to write, with a CSV copy beside it (default %(default)s, "
                         "relative to the current directory: from the project root, the "
                         "archive's own table, which this run then replaces)")
    st.add_argument("--all", action="store_true", help="include the slower cases")
    st.add_argument("--jobs", type=int, default=1,
                    help="parallel jobs (joblib; default %(default)d)")
    st.set_defaults(func=cmd_stability)

    pr = sub.add_parser("profile", help="time per phase of the step (neighbours, CG, ...)",
                        description="Runs the droplet at --l0 (or a lone particle, --lone) and "
                                    "prints the time per step of each phase of the step "
                                    "(neighbour list, forces, number density, Poisson "
                                    "assembly and CG, correction) and the CG iterations a "
                                    "solve; --size-k-overhead and --flow-overhead time what the "
                                    "size-aware k and the flow scene add to a step.")
    pr.add_argument("--l0", type=float, default=REFERENCE_L0_MM,
                    help="particle spacing in mm of the droplet (default %(default)g)")
    pr.add_argument("--k", type=float, default=None,
                    help="default: the optimal k at --l0 in results/tables/optimal_k.nc")
    pr.add_argument("--angle", type=float, default=P.ALPHA_REFERENCE_DEG,
                    help="slope angle in degrees (default %(default)g)")
    pr.add_argument("--steps", type=int, default=2000, help="timed steps (default %(default)d)")
    pr.add_argument("--warmup", type=int, default=PROFILE_WARMUP_STEPS,
                    help="steps run before the timing starts, so that the droplet has its "
                         "sliding shape (default %(default)d)")
    pr.add_argument("--lone", action="store_true", help="one particle at the resting height")
    pr.add_argument("--dt", type=float, default=None, help=f"time step in s (default {_NU.dt_s:g})")
    _add_threads(pr)
    pr.add_argument("--size-k-overhead", action="store_true",
                    help="time the droplet with the constant k and with the size-aware k (a map "
                         "giving every size that k: the same steps), alternated: what the "
                         "per-cluster lookup costs")
    pr.add_argument("--deflation-min-rows", type=int, default=None, metavar="N",
                    help=f"rows of the largest body from which the CG is deflated (default "
                         f"{_NU.deflation_min_rows}; 0: never; README 'Deflation')")
    pr.add_argument("--flow-overhead", action="store_true",
                    help="time the same droplet in the droplet loop and in the flow loop")
    pr.set_defaults(func=cmd_profile)
    return ap


# the commands that take --allow-unstable-dt (_add_numerics)
_UNSTABLE_DT_COMMANDS = ("droplet", "flow")


def _for_the_command(message, command):
    """A solver's error as the command's user reads it: the switch by its option's name, and
    only where the command has it (bench and profile time stable runs only)."""
    if command in _UNSTABLE_DT_COMMANDS:
        return message.replace(P.UNSTABLE_DT_SWITCH, "pass --allow-unstable-dt")
    # bench and profile take no relaxation reference step: only the dt message reaches them
    return message.replace(f", or {P.UNSTABLE_DT_SWITCH} to run it anyway", " with --dt")


_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def _join_negative_numbers(argv):
    """['--dt', '-1e-5'] as ['--dt=-1e-5']: argparse reads a negative number with an exponent
    as an option ("expected one argument"), so its value would not reach the range check."""
    out = []
    for tok in argv:
        if out and _NUMBER.match(tok) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv=None):
    ap = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    a = ap.parse_args(_join_negative_numbers(argv))
    for name, value in vars(a).items():
        if isinstance(value, float) and value == 0.0:
            setattr(a, name, 0.0)          # -0 as 0: a file named angle_deg=-0, a -0.0000 m/s
    # the command as given, for the output file's provenance (attribute "command")
    a.command_line = shlex.join(["mps", *argv])
    a.changed = _changed_options(ap, a)
    try:
        return a.func(a)
    except ParameterError as e:
        print(f"mps {a.command}: error: {_for_the_command(str(e), a.command)}", file=sys.stderr)
        return 2
    except OutputError as e:
        print(f"mps {a.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # held until the compiled step returned (mps/interrupts.py); outputs are written
        # whole or not at all (provenance.write_netcdf), so nothing is left half-written
        print(f"\nmps {a.command}: interrupted; no output written for the unfinished run",
              file=sys.stderr)
        return 130


def console_main():
    """The `mps` command: main() in a process of its own, which ends with the command."""
    from .process import freeze_long_lived
    freeze_long_lived()
    try:
        return main()
    except BrokenPipeError:
        # the reader left early (`mps constants | head`): no traceback; the Python docs' recipe
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(console_main())
