"""Aggregate per-run files into one table (netCDF + plain CSV copies with sidecars)."""
import logging
from pathlib import Path

from mps import study
from mps.process import freeze_long_lived, quiet_interrupt

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("tables.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821
config = sm.config
name = sm.params.table
load = study.load_all


def write(ds, table_name, prefix=""):
    """Write the table; the CSVs written must be exactly the rule's declared outputs."""
    written = study.write_table(ds, sm.output[f"{prefix}nc"])
    written = {str(Path(p)) for p in written} | {str(Path(p)) + ".json" for p in written}
    declared = {str(Path(v)) for k, v in sm.output.items()
                if k.startswith("runs_") == bool(prefix) and k != f"{prefix}nc"}
    if written != declared:
        raise RuntimeError(f"table {table_name}: CSV copies {sorted(written)} != declared {sorted(declared)}")


with study.log_to(sm.log[0]):
    if name == "angle_k":
        write(study.angle_k_table(load(sm.input), config), name)
    elif name == "optimal_k":
        table, runs = study.optimal_k_table(load(sm.input), config["optimal_k"]["mode_f_count"], config)
        write(table, name)
        write(runs, "optimal_k_runs", "runs_")
        log.info(table[["k_opt", "velocity_at_k_opt", "residual", "contact_fraction"]].to_dataframe())
    elif name == "mode_fits":
        (opt,) = load(sm.input)
        ds = study.mode_fits_table(opt, config["optimal_k"]["mode_f_count"], config["target_velocity_m_s"],
                                   config["optimal_k"]["angle_deg"], config)
        write(ds, name)
        log.info(ds)
    elif name == "reference":
        (ref,) = load(sm.input)
        write(study.reference_table(ref, config["target_velocity_m_s"], config), name)
    elif name == "shapes":
        write(study.shapes_table(load(sm.input), config), name)
    elif name == "flow_stats":
        ds = study.flow_table(load(sm.input), config)
        write(ds, name)
        log.info(ds[["vx_mean", "vx_std", "n_m"]].to_dataframe())
    elif name == "drift":
        ds = study.drift_table([study.drop_snapshots(d) for d in load(sm.input)], config)
        write(ds, name)
        log.info(ds[["k", "terminal_velocity", "terminal_drift", "relative_change"]].to_dataframe())
    elif name == "dims_compare":
        opt2, fits2, opt3, fits3 = load([sm.input.optimal_k_2d, sm.input.mode_fits_2d,
                                         sm.input.optimal_k_3d, sm.input.mode_fits_3d])
        ds = study.dims_compare_table(opt2, fits2, opt3, fits3, config)
        write(ds, name)
        log.info(ds[["k_opt", "theory_ratio"]].to_dataframe())
    elif name == "dt_convergence":
        from mps.study.dt_convergence import dt_convergence_table
        ds = dt_convergence_table(load(sm.input), config)
        write(ds, name)
        log.info(ds[["l0_mm", "dt_s", "relaxation", "start", "terminal_velocity"]].to_dataframe())
    else:
        raise ValueError(f"unknown table {name}")
