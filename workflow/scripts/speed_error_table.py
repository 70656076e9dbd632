"""The speed-vs-error table (netCDF + CSV) from the per-run files and flow tables."""
import xarray as xr

from mps import study
from mps.speed_error import speed_error_table

sm = snakemake  # noqa: F821


load = study.load_all


with study.log_to(sm.log[0]):
    fs = None
    if sm.input.flow_stats:
        with xr.open_dataset(sm.input.flow_stats if isinstance(sm.input.flow_stats, str)
                             else sm.input.flow_stats[0]) as f:
            fs = f.load()
    ds = speed_error_table(load(sm.input.droplets), load(sm.input.dt), fs,
                           load(sm.input.flow_runs), sm.config["speed_error"]["finest_l0_mm"],
                           sm.config)
    ds.to_dataframe  # noqa: B018  (tables of three dims: CSV holds each group)
    from mps.provenance import write_netcdf, write_text
    write_netcdf(ds, sm.output.nc)
    parts = []
    for dim in ("droplet", "dt_case", "flow_case"):
        names = [v for v in ds.data_vars if ds[v].dims == (dim,)]
        if names:
            df = ds[names].to_dataframe()
            df.insert(0, "group", dim)
            parts.append(df.reset_index(drop=True).to_csv(index=False))
    write_text("\n".join(parts), sm.output.csv)
    print(ds)
