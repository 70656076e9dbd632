"""Tables of the size-aware k (mps.study.size_k): size_reference and k_map, size_check, or
flow_size_k."""
import logging

import xarray as xr

from mps import flow_reference as FR
from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.study import size_k as SK
from mps.study.archive import write_table
from mps.variables import keep_config

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("size_k_tables.py")  # Ctrl-C: one line and exit 130, no traceback

sm = snakemake  # noqa: F821
config = sm.config
log = logging.getLogger("mps.workflow")


def finish(ds, n_inputs):
    ds.attrs["n_source_files"] = n_inputs
    ds.attrs["config_size_k"] = str(config["size_k"])
    return keep_config(ds, config)                        # dt_s, numerics, ...


with study.log_to(sm.log[0]):
    sec = config["size_k"]
    if sm.params.table == "k_map":
        runs = study.load_all(sm.input.reference)
        ref = SK.size_reference_table(runs, sec["held_out_diameters_mm"], sec.get("curve_diameters_mm", []))
        write_table(finish(ref, len(runs)), sm.output.reference, ("diameter_mm",),
                    declared_csvs=[sm.output.reference_csv, sm.output.reference_seed_csv])
        u_by_d = {round(float(d), 3): (float(ref.u_ref.sel(diameter_mm=round(float(d), 3))),
                                       float(ref.u_ref_std.sel(diameter_mm=round(float(d), 3))))
                  for d in sec["diameters_mm"]}
        searches = {}
        for path in sm.input.searches:
            with xr.open_dataset(path) as s:
                s = s.load()
            searches[(round(float(s.attrs["l0_mm"]), 3), round(float(s.attrs["diameter_mm"]), 3))] = s
        entries = {}
        for l0 in sec["l0_mm"]:
            for d in sec["diameters_mm"]:
                key = (round(float(l0), 3), round(float(d), 3))
                entries[key] = SK.map_entry(config, l0, d, u_by_d[key[1]][0], float(sm.params.k_ref),
                                            searches.get(key))
        kmap = SK.k_map_table(config, entries, u_by_d, curve=SK.reference_curve(ref))
        write_table(finish(kmap, len(runs) + len(searches)), sm.output.k_map, ("l0_mm", "diameter_mm"),
                    declared_csvs=[sm.output.k_map_csv, sm.output.k_map_curve_csv])
        log.info("%s", ref[["u_ref", "u_ref_std", "n_particles"]].to_dataframe())
        log.info("%s", kmap.k_opt.to_pandas())
    elif sm.params.table == "size_check":
        with xr.open_dataset(sm.input.reference) as r:
            ref = r.load()
        runs = study.load_all(sm.input.checks)
        tab = SK.finish_check(SK.size_check_table(runs, ref), SK.target_tolerance(config))
        write_table(finish(tab, len(runs)), sm.output.check, ("k_model", "diameter_mm", "l0_mm"),
                    declared_csvs=[sm.output.check_csv, sm.output.check_seed_csv])
        log.info("%s", tab.error_rel.to_dataframe())
    elif sm.params.table == "flow_size_k":
        # the flow with the size-aware k, and the constant-k cases, against the reference flow
        size_runs = study.load_all(sm.input.flows)
        const_runs = study.load_all(sm.input.coarse)
        _, ref_pool = FR.line_table(study.load_all(sm.input.reference_flow), "reference")
        size_pool = FR.pooled(size_runs)
        const_pool = FR.pooled(const_runs)
        flow = SK.flow_versus(FR.versus_reference(const_pool, ref_pool),
                              FR.versus_reference(size_pool, ref_pool))
        write_table(finish(flow, len(size_runs) + len(const_runs)), sm.output.flow, ("case",),
                    declared_csvs=[sm.output.flow_csv])
        log.info("%s", flow.to_dataframe())
    else:
        raise ValueError(f"unknown table {sm.params.table}")
