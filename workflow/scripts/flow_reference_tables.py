"""Tables of the flow against the reference, the regime map and the inlet families."""
import json

import numpy as np
import xarray as xr

from mps import flow_reference as FR
from mps import study
from mps.provenance import provenance_attrs, write_netcdf

sm = snakemake  # noqa: F821
name = sm.params.table
REF_L0 = round(float(sm.config["flow_reference"]["l0_mm"]), 3)


def load(paths):
    out = []
    for p in paths:
        with xr.open_dataset(p) as d:
            out.append(d.load())
    return out


def finish(ds, inputs):
    ds.attrs.update(provenance_attrs())
    ds.attrs["config_flow_reference"] = json.dumps(sm.config["flow_reference"])
    ds.attrs["n_source_files"] = len(inputs)
    ds.attrs["Conventions"] = "CF-1.8"
    return ds


def write(ds, nc, csv, dims=("case",)):
    write_netcdf(ds, nc)
    FR.write_csv(ds, csv, dims)


with study.log_to(sm.log[0]):
    if name == "reference_flow":
        ref_ds = load(sm.input.reference)
        coarse_ds = load(sm.input.coarse)
        ref_table, ref_pool = FR.line_table(ref_ds, "Water flow at the reference resolution")
        _, coarse_pool = FR.line_table(coarse_ds, "coarse")
        versus = FR.versus_reference(coarse_pool, ref_pool)
        write(finish(ref_table, sm.input.reference), sm.output.reference, sm.output.reference_csv)
        write(finish(versus, sm.input.reference + sm.input.coarse), sm.output.versus, sm.output.versus_csv)
        print(ref_table[["inflow_mm2_s", "vx_mean", "vx_std", "n_m", "cluster_size_median"]].to_dataframe())
        print(versus[["l0_mm", "inflow_mm2_s", "mean_error", "wasserstein1_m_s"]].to_dataframe())
    elif name == "flow_regime":
        runs = load(sm.input.regime) + load(sm.input.reference)
        table, _ = FR.line_table(runs, "Water flow: line statistics against inflow (regime map)")
        exps = FR.regime_exponents(table)
        table = finish(table, sm.input.regime + sm.input.reference)
        for k, v in exps.items():
            table[k] = v
        write(table, sm.output.nc, sm.output.csv)
        FR.write_csv(exps, sm.output.exponents_csv, ("l0",))
        print(table[["l0_mm", "inflow_mm2_s", "vx_mean", "vx_std", "one_layer_fraction"]].to_dataframe())
        print(exps.to_dataframe())
    elif name == "flow_inlets":
        runs = load(sm.input.inlets)
        table, pool = FR.line_table(runs, "Water flow: the inlet families")
        ref_pool = {k: v for k, v in pool.items() if k[1] == REF_L0}
        coarse_pool = {k: v for k, v in pool.items() if k[1] != REF_L0}
        versus = FR.versus_reference(coarse_pool, ref_pool)
        write(finish(table, sm.input.inlets), sm.output.nc, sm.output.csv)
        FR.write_csv(finish(versus, sm.input.inlets), sm.output.versus_csv, ("case",))
        print(table[["inlet", "l0_mm", "inflow_mm2_s", "vx_mean", "vx_std", "ejections_total",
                     "delivered_inflow_mean"]].to_dataframe())
    else:
        raise ValueError(f"unknown table {name}")
    del np
