"""One run of the size-aware-k study (mps.study.size_k) -> one netCDF:
a reference start of a droplet size, a k search for (l0, D), a held-out check, a flow."""
import logging

from mps import api, study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.provenance import write_netcdf
from mps.study import size_k as SK

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("size_k_run.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
config, w, kind = sm.config, sm.wildcards, sm.params.kind

with study.log_to(sm.log[0]):
    if kind == "size_reference":
        case = SK.reference_case(config, float(w.d), int(w.seed), float(sm.params.k))
        log.info(case)
        ds = study.run_droplet_case(case)
        log.info(f"D={w.d} mm seed={w.seed}: N={int(ds.n_particles)} u={float(ds.terminal_velocity):.4f} m/s "
                 f"status {ds.attrs['status']}, {float(ds.wall_time_s):.1f} s")
    elif kind == "search":
        runs = study.load_all(sm.input.reference)
        target, spread, n_ok = SK.u_ref(runs)
        if n_ok == 0:
            raise RuntimeError(f"no reference start of D = {w.d} mm ended ok: no target")
        case = SK.size_search_case(config, float(w.l0), float(w.d), target)
        log.info(f"target u_ref({w.d} mm) = {target:.4f} +- {spread:.4f} m/s ({n_ok} starts); {case}")
        ds = study.run_search(case, cache_dir=sm.params.cache_dir, log="logging")
    elif kind == "check":
        l0, d, seed = float(w.l0), float(w.d), int(w.seed)
        k = None if w.model == "size" else float(sm.params.k)
        run = study.run_kwargs(config)
        numerics = run.pop("numerics")
        ds = api.run_droplet(l0, k, float(config["optimal_k"]["angle_deg"]), diameter_mm=d,
                             k_model=w.model, k_map=sm.input.k_map if w.model == "size" else None,
                             perturb_l0=SK.start_perturbation(config, seed), seed=seed,
                             **run, **numerics)
        log.info(f"{w.model} D={d} l0={l0} seed={seed}: N={int(ds.n_particles)} "
                 f"u={float(ds.terminal_velocity):.4f} m/s")
    elif kind == "flow":
        fref = config["flow_reference"]
        ds = api.run_flow(float(w.l0), None, float(w.q), int(w.seed), angle_deg=fref["angle_deg"],
                          t_end_s=fref["t_end_s"], line_mm=fref["line_mm"], inlet=fref["inlet"],
                          k_model="size", k_map=sm.input.k_map, **study.flow_numerics(config))
        log.info(f"size-k flow {w}: {int(ds.line_count)} crossings, mean {float(ds.line_vx_mean):.4f} m/s, "
                 f"ejections {int(ds.ejections)}, status {ds.attrs['status']}")
    else:
        raise ValueError(f"unknown kind {kind}")
    write_netcdf(ds, sm.output[0])
