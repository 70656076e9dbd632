"""Aggregate per-run files into one table (netCDF + CSV copies)."""
from pathlib import Path

from mps import fits, study

sm = snakemake  # noqa: F821
config = sm.config
name = sm.params.table


load = study.load_all


def check(written, declared):
    """The CSV copies written must be exactly the rule's declared outputs."""
    written = {str(Path(p)) for p in written}
    declared = {str(Path(p)) for p in declared}
    if written != declared:
        raise RuntimeError(f"table {name}: CSV copies {sorted(written)} != declared {sorted(declared)}")


with study.log_to(sm.log[0]):
    if name == "angle_k":
        ds = study.angle_k_table(load(sm.input), config)
        check(study.write_table(ds, sm.output.nc), [sm.output.csv])
    elif name == "optimal_k":
        table, runs = study.optimal_k_table(load(sm.input), config["optimal_k"]["mode_f_count"], config)
        check(study.write_table(table, sm.output.nc), [sm.output.csv])
        check(study.write_table(runs, sm.output.runs_nc), [sm.output.runs_csv])
        print(table[["k_opt", "velocity_at_k_opt", "residual", "contact_fraction"]].to_dataframe())
    elif name == "mode_fits":
        (opt,) = load(sm.input)
        ds = fits.mode_fits_table(opt, config["optimal_k"]["mode_f_count"],
                                  config["target_velocity_m_s"], config["optimal_k"]["angle_deg"], config)
        check(study.write_table(ds, sm.output.nc, ("mode",)), [sm.output.csv, sm.output.split_csv])
        print(ds)
    elif name == "reference":
        (ref,) = load(sm.input)
        ds = study.reference_table(ref, config["target_velocity_m_s"], config)
        check(study.write_table(ds, sm.output.nc), [sm.output.csv])
    elif name == "shapes":
        ds = study.shapes_table(load(sm.input), config)
        check(study.write_table(ds, sm.output.nc, ("l0_mm", "particle")), [sm.output.csv])
    elif name == "flow_stats":
        ds = study.flow_table(load(sm.input), config)
        check(study.write_table(ds, sm.output.nc, ("case",)), [sm.output.csv, sm.output.seed_csv])
        print(ds[["vx_mean", "vx_std", "n_m"]].to_dataframe())
    elif name == "drift":
        ds = study.drift_table([study.drop_snapshots(d) for d in load(sm.input)], config)
        check(study.write_table(ds, sm.output.nc, ("l0_mm", "time")), [sm.output.csv])
        print(ds[["k", "terminal_velocity", "terminal_drift", "relative_change"]].to_dataframe())
    else:
        raise ValueError(f"unknown table {name}")
