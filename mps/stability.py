"""A suite of hard cases (issue: numerical stability): does each run, does the
solver detect trouble and stop with a reason, is nothing lost?

Each case is one droplet run (flows are in the study's flow tables). The table
has one row per case with the run's status, the time of divergence, the limits
that dt was measured against, and the particle bookkeeping.
"""

from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd
import xarray as xr

from .api import make_params, run_droplet
from .params import Numerics, Physics, stability_limits
from .variables import finish_dataset
from .wall import wall_z_direct


@dataclass(frozen=True)
class Case:
    name: str
    l0_mm: float
    k: float
    angle_deg: float = Physics.angle_deg
    t_end_s: float = 0.3
    theta_deg: float = Physics.theta_deg
    dt_s: float = Numerics.dt_s
    lone: bool = False                 # a single particle at the resting height
    expect: str = "ok"                 # "ok" or "diverged": what a sound solver must report
    quick: bool = True                 # cheap enough for CI
    numerics: dict = field(default_factory=dict)


CASES = [
    Case("lone particle N=1 (no Poisson solve)", 4.254, 250.0, t_end_s=0.5),
    Case("pair N=2", 3.008, 123.3, t_end_s=0.5),
    Case("N=4", 2.127, 61.7, t_end_s=0.5),
    Case("explicit friction dt*gamma=0.9", 2.0, 61500.0, t_end_s=0.01, lone=True,
         numerics={"implicit_friction": False}),
    Case("explicit friction dt*gamma=1.5 (past dt*gamma<1)", 2.0, 102500.0, t_end_s=0.01,
         lone=True, numerics={"implicit_friction": False, "check_dt": False}),
    Case("explicit friction dt*gamma=2.9 (past dt*gamma<2)", 2.0, 2.0e5, t_end_s=0.01, lone=True,
         expect="diverged", numerics={"implicit_friction": False, "check_dt": False}),
    Case("implicit friction dt*gamma=2.9", 2.0, 2.0e5, t_end_s=0.01, lone=True),
    Case("implicit friction droplet k=2000 (dt*gamma=2.9 at the wall)", 0.2, 2000.0, t_end_s=0.05),
    Case("vertical wall alpha=90", 1.0, 15.0, angle_deg=90.0),
    Case("vertical wall alpha=90, l0=0.5", 0.5, 19.0, angle_deg=90.0),
    Case("horizontal wall alpha=0", 0.5, 19.0, angle_deg=0.0),
    Case("contact angle 60", 0.5, 19.0, theta_deg=60.0),
    Case("contact angle 120", 0.5, 19.0, theta_deg=120.0),
    Case("contact angle 60, l0=1.0", 1.0, 15.0, theta_deg=60.0),
    Case("contact angle 120, l0=1.0", 1.0, 15.0, theta_deg=120.0),
    Case("dt at the capillary limit, l0=0.5", 0.5, 19.0, dt_s=2.6e-4, t_end_s=0.5),
    Case("dt 1.5x past the capillary limit, l0=0.5", 0.5, 19.0, dt_s=3.9e-4, t_end_s=0.5,
         expect="diverged", numerics={"check_dt": False}),
    Case("dt 3x past the capillary limit, l0=0.2", 0.2, 14.3, dt_s=2.0e-4, t_end_s=0.1,
         expect="diverged", numerics={"check_dt": False}),
    Case("dt at the capillary limit, l0=1.0", 1.0, 15.0, dt_s=7.3e-4, t_end_s=1.0),
    Case("dt 2x past the capillary limit, l0=1.0", 1.0, 15.0, dt_s=1.46e-3, t_end_s=1.0,
         expect="diverged", numerics={"check_dt": False}),
    Case("no collision model, l0=1.0 (stabiliser off)", 1.0, 15.0, t_end_s=2.0,
         expect="either", numerics={"collision": False}),
    Case("negative pressure kept, l0=0.5 (stabiliser off)", 0.5, 19.0, t_end_s=1.0,
         expect="either", numerics={"clamp_negative_pressure": False}),
    Case("reference droplet l0=0.2, 0.1 s", 0.2, 14.3, t_end_s=0.1, quick=False),
]


def run_case(case: Case) -> dict:
    positions = [[0.0, case.l0_mm * 1e-3]] if case.lone else None
    p = make_params(case.l0_mm, case.k, case.angle_deg, case.dt_s, case.theta_deg, **case.numerics)
    lim = stability_limits(p, wall_z_direct(p.numerics.h_wall, p.numerics.re))
    ds = run_droplet(case.l0_mm, case.k, case.angle_deg, t_end_s=case.t_end_s, dt_s=case.dt_s,
                     theta_deg=case.theta_deg, sample_dt_s=min(0.01, case.t_end_s / 10),
                     positions=positions, **case.numerics)
    status = ds.attrs["status"]
    n = int(ds.n_particles)
    counted = ds.n_main.values + ds.n_detached.values
    row = asdict(case)
    row.pop("numerics")
    row.update({
        "numerics": ",".join(f"{k}={v}" for k, v in case.numerics.items()),
        "status": status,
        "diverged": status != "ok",
        "as_expected": case.expect == "either" or (status == "ok") == (case.expect == "ok"),
        "diverged_time_s": float(ds.attrs["diverged_time_s"]),
        "n_particles": n,
        "particles_accounted": bool(np.all(counted == n)),
        "finite_samples": bool(np.isfinite(ds.vx.values).all()),
        "n_detached_max": int(ds.n_detached_max),
        "max_speed_m_s": float(np.nanmax(ds.max_speed.values)),
        "terminal_velocity_m_s": float(ds.terminal_velocity),
        "dt_capillary_limit_s": lim["capillary"],
        "dt_viscous_limit_s": lim["viscous"],
        "dt_friction_explicit_limit_s": lim["friction_explicit"],
        "wall_time_s": float(ds.wall_time_s),
    })
    return row


def run_suite(quick=True, n_jobs=1):
    cases = [c for c in CASES if c.quick or not quick]
    if n_jobs == 1:
        rows = [run_case(c) for c in cases]
    else:
        from joblib import Parallel, delayed
        rows = Parallel(n_jobs=n_jobs)(delayed(run_case)(c) for c in cases)
    return rows


def suite_dataset(rows):
    df = pd.DataFrame(rows)
    ds = xr.Dataset.from_dataframe(df.set_index(pd.Index(range(len(df)), name="case")))
    for name in ds.data_vars:
        if ds[name].dtype == bool:
            ds[name] = ds[name].astype("int8")
            ds[name].attrs.update({"flag_values": "0 1", "flag_meanings": "false true"})
    ds = finish_dataset(ds, "stability suite of hard cases", context="stability", writer="mps.stability")
    return ds, df
