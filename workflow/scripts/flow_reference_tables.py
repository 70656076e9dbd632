"""Tables of the flow against the reference, the regime map and the inlet families."""
import logging

from mps import flow_reference as FR
from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.study.archive import write_table
from mps.variables import keep_config

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_reference_tables.py")  # Ctrl-C: one line and exit 130, no traceback

sm = snakemake  # noqa: F821
name = sm.params.table
REF_L0 = round(float(sm.config["flow_reference"]["l0_mm"]), 3)
log = logging.getLogger("mps.workflow")


def finish(ds, inputs):
    ds.attrs["n_source_files"] = len(inputs)
    ds.attrs["config_flow_reference"] = str(sm.config["flow_reference"])
    return keep_config(ds, sm.config)                        # dt_s, numerics, ...


with study.log_to(sm.log[0]):
    if name == "reference_flow":
        ref_table, ref_pool = FR.line_table(study.load_all(sm.input.reference),
                                            "Water flow at the reference resolution")
        _, coarse_pool = FR.line_table(study.load_all(sm.input.coarse), "coarse")
        versus = FR.versus_reference(coarse_pool, ref_pool)
        write_table(finish(ref_table, sm.input.reference), sm.output.reference, ("case",),
                    declared_csvs=[sm.output.reference_csv, sm.output.reference_bins_csv,
                                   sm.output.reference_sizes_csv])
        write_table(finish(versus, sm.input.reference + sm.input.coarse), sm.output.versus, ("case",),
                    declared_csvs=[sm.output.versus_csv])
        log.info("%s", ref_table[["inflow_mm2_s", "vx_mean", "vx_std", "n_m"]].to_dataframe())
        log.info("%s", versus[["l0_mm", "inflow_mm2_s", "mean_error", "wasserstein1_m_s"]].to_dataframe())
    elif name == "flow_regime":
        runs = study.load_all(sm.input.regime) + study.load_all(sm.input.reference)
        table, _ = FR.line_table(runs, "Water flow: line statistics against inflow (regime map)")
        exps = FR.regime_exponents(table)
        write_table(finish(table, runs), sm.output.nc, ("case",),
                    declared_csvs=[sm.output.csv, sm.output.bins_csv, sm.output.sizes_csv])
        write_table(finish(exps, runs), sm.output.exponents, ("l0_mm",),
                    declared_csvs=[sm.output.exponents_csv])
        log.info("%s", table[["l0_mm", "inflow_mm2_s", "vx_mean", "vx_std",
                              "one_layer_fraction"]].to_dataframe())
        log.info("%s", exps.to_dataframe())
    elif name == "flow_inlets":
        runs = study.load_all(sm.input.inlets)
        table, pool = FR.line_table(runs, "Water flow: the inlet families")
        ref_pool = {k: v for k, v in pool.items() if k[1] == REF_L0}
        coarse_pool = {k: v for k, v in pool.items() if k[1] != REF_L0}
        versus = FR.versus_reference(coarse_pool, ref_pool)
        write_table(finish(table, runs), sm.output.nc, ("case",),
                    declared_csvs=[sm.output.csv, sm.output.bins_csv, sm.output.sizes_csv])
        write_table(finish(versus, runs), sm.output.versus, ("case",), declared_csvs=[sm.output.versus_csv])
        log.info("%s", table[["inlet", "l0_mm", "inflow_mm2_s", "vx_mean", "vx_std", "ejections_total",
                              "delivered_inflow_mean"]].to_dataframe())
    else:
        raise ValueError(f"unknown table {name}")
