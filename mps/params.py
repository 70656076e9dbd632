"""Physical and numerical parameters, their validation and stability limits.

SI units inside (m, s, kg). Defaults are the paper's Table 1; the stabilisers
the paper leaves unsaid (docs/design.md §1) follow the MPS textbook (Koshizuka et al.
2014, ref. [5]) and can each be switched off.
"""

import dataclasses
import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from .errors import ParameterError  # noqa: F401  (its home is mps.errors; imported from here too)

CAPILLARY_SAFETY = 0.5
# how a dt past its stability limits is run anyway, in every such message: the command line
# (mps.cli) and the workflow (mps.study.cases) put their own switch's name in its place
UNSTABLE_DT_SWITCH = "pass check_dt=False / --allow-unstable-dt"
MAX_STEP_RETRIES = 6               # a rejected step split into at most 2^6 sub-steps

# Water-flow inlet families (mps.scenes.flow says what each creates and why).
INLETS = ("column", "rest", "film", "droplet")
# the inlets whose sites are a column of n_ports ports (mps/scenes/flow.py); the film and
# droplet inlets create at one place
PORTED_INLETS = ("column", "rest")
DEFAULT_INLET = "column"
DROPLET_DIAMETER_MM = 4.8         # the droplet study's size (paper 3, Table 2)
INLET_DROPLET_DIAMETER_MM = DROPLET_DIAMETER_MM
TABLE1_DT_S = 5.0e-5              # the paper's time step (Table 1)




@dataclass(frozen=True)
class Physics:
    rho_kg_m3: float = 1000.0
    nu_m2_s: float = 1.0e-6
    sigma_n_m: float = 0.07275
    theta_deg: float = 90.0          # static contact angle (Young, eq. 10)
    g_m_s2: float = 9.8
    angle_deg: float = 50.0          # slope angle alpha, put into gravity
    k: float = 1.0                   # Hattori's roughness (eq. 15)


@dataclass(frozen=True)
class Numerics:
    dt_s: float = TABLE1_DT_S
    beta: float = 0.97               # free-surface threshold (eq. 5)
    re_grad: float = 2.1             # in units of l0
    re: float = 3.1                  # number density, Laplacian, surface tension
    h_wall: float = 1.0              # eq. 13 distance h, in units of l0
    # Stabilisers (textbook practice; see README "Stabilisers")
    collision: bool = True
    collision_distance: float = 0.5  # in units of l0
    restitution: float = 0.2
    clamp_negative_pressure: bool = True
    compressibility_1_pa: float = 0.45e-9
    relaxation: float = 0.2          # factor on the PPE source term (textbook value)
    # > 0: below this step the factor is scaled by (dt / it)^2, so that a density error makes
    # the same pressure at every smaller dt (effective_relaxation, README "Time step"; for
    # studies of dt at one l0: TABLE1_DT_S; at most the l0's capillary limit). 0 (default, the
    # paper's scheme): the textbook's factor at every dt; droplets shed particles at 1e-5 s.
    relaxation_reference_dt_s: float = 0.0
    implicit_friction: bool = True   # wall friction u/(1 + dt*gamma), else explicit
    # Linear solver and neighbour list
    cg_tol: float = 1.0e-6           # on the SSOR-preconditioned residual; README "CG tolerance"
    cg_max_iter: int = 500
    ssor_omega: float = 1.2          # SSOR preconditioner's relaxation, 0 < omega < 2
    # One CG a body (connected block of the Poisson matrix), each stopped on its own residual,
    # instead of one CG over every body at once (mps/bodies.py, README "One CG a body")
    cg_per_body: bool = False
    # Poisson rows of the largest body from which the CG takes the aggregation multigrid
    # preconditioner (mps/multilevel.py) instead of SSOR; 0: never (the default: the deflation
    # below is faster at every size measured, 1,810 to 45,239 particles, README "Deflation";
    # multilevel.ML_MIN_ROWS is its measured crossover against SSOR alone). It takes precedence.
    multilevel_min_rows: int = 0
    # Rows of the largest body from which the 2D CG is deflated (mps/deflation.py: DEF1 with SSOR,
    # aggregates of deflation_agg_rows consecutive rows): its iterations hardly grow with the
    # body (9-11 from 1,810 to 45,239 particles against SSOR's 22-70); 0: never. 5,000: it pays
    # from about 2,000 rows, clearly from 5,000 (README "Deflation").
    deflation_min_rows: int = 5000
    deflation_agg_rows: int = 12
    skin: float = 0.5                # Verlet skin, in units of l0
    # Runtime divergence guard: a particle moving more than this many l0 in a step
    max_step_l0: float = 1.0
    # A step the guard rejects is taken again from its start as 2, then 4, ... sub-steps of
    # dt / 2^h, up to h = step_retries (0: the run stops there, diverged). A run none of whose
    # steps is rejected is the same bit for bit (README "Stabilisers").
    step_retries: int = 2
    check_dt: bool = True            # refuse a dt past the stability limits
    # Threads of the step (README "Threads"); 1: the serial step. Only large runs use them.
    threads: int = 1


@dataclass(frozen=True)
class Params:
    l0_m: float
    physics: Physics = field(default_factory=Physics)
    numerics: Numerics = field(default_factory=Numerics)
    dim: int = 2                     # 2: the paper; 3: the same method in 3D (docs/design.md §5)

    def replace(self, **changes):
        """A copy with fields changed by name, whichever group holds them."""
        top, phys, num = {}, {}, {}
        pf = {f.name for f in dataclasses.fields(Physics)}
        nf = {f.name for f in dataclasses.fields(Numerics)}
        for key, value in changes.items():
            if key in ("l0_m", "dim"):
                top[key] = value
            elif key in pf:
                phys[key] = value
            elif key in nf:
                num[key] = value
            else:
                raise ParameterError(f"unknown parameter '{key}'")
        return Params(
            l0_m=top.get("l0_m", self.l0_m),
            physics=dataclasses.replace(self.physics, **phys),
            numerics=dataclasses.replace(self.numerics, **num),
            dim=top.get("dim", self.dim),
        )

    def as_attrs(self):
        """Flat dict of every parameter, for netCDF attributes."""
        out = {"l0_mm": self.l0_m * 1e3}
        if self.dim != 2:  # 2D attributes as they always were
            out["dim"] = int(self.dim)
        for group in (self.physics, self.numerics):
            for f in dataclasses.fields(group):
                v = getattr(group, f.name)
                out[f.name] = int(v) if isinstance(v, bool) else v
        out["relaxation_effective"] = effective_relaxation(self.numerics)  # what the PPE used
        return out


def parameter_names():
    """Every name Params.replace takes: Physics' and Numerics' fields, l0_m and dim."""
    return ({f.name for f in dataclasses.fields(Physics)} | {f.name for f in dataclasses.fields(Numerics)}
            | {"l0_m", "dim"})


@dataclass(frozen=True)
class Derived:
    """Constants every step needs, computed once from Params (SI units)."""
    n0: float
    n0_grad: float
    lambda0_m2: float
    lattice_sum_s_m3: float
    c_ff: float                    # N/m^3 (per unit depth) in 2D, N/m^2 in 3D, eq. 7-9
    c_fs: float                    # eq. 10
    mass_kg_m: float               # rho l0^2 (per unit depth), eq. 11; rho l0^3 (kg) in 3D
    friction_per_z_1_s: float      # 4 d nu k / (lambda0 n0): times Z gives 1/s (eq. 16)
    gx: float
    gy: float                      # 2D: -g cos(alpha); 3D: 0 (the slope's width)
    gz: float = 0.0                # 3D: -g cos(alpha), the wall normal along z


def derive(p: Params) -> Derived:
    from . import kernels  # numba: here, not at import (the Snakefile reads params)
    l0 = p.l0_m
    ph, num = p.physics, p.numerics
    dim = kernels.check_dim(p.dim)
    n0 = kernels.lattice_n0(num.re, dim)
    lam = kernels.lattice_lambda0(num.re, dim) * l0 * l0
    s = kernels.surface_tension_lattice_sum(num.re, dim) * l0 ** 3
    # Kondo: |C_ff| S = 2 sigma l0 (2D, per unit depth) or 2 sigma l0^2 (3D, per unit area)
    c_ff = 2.0 * ph.sigma_n_m * l0 / s if dim == 2 else 2.0 * ph.sigma_n_m * l0 * l0 / s
    c_fs = c_ff * (1.0 + math.cos(math.radians(ph.theta_deg))) / 2.0
    a = math.radians(ph.angle_deg)
    g_normal = -ph.g_m_s2 * math.cos(a)   # along the wall normal: y in 2D, z in 3D
    return Derived(
        n0=n0,
        n0_grad=kernels.lattice_n0(num.re_grad, dim),
        lambda0_m2=lam,
        lattice_sum_s_m3=s,
        c_ff=c_ff,
        c_fs=c_fs,
        mass_kg_m=ph.rho_kg_m3 * l0 * l0 if dim == 2 else ph.rho_kg_m3 * l0 * l0 * l0,
        friction_per_z_1_s=4.0 * dim * ph.nu_m2_s * ph.k / (lam * n0),
        gx=ph.g_m_s2 * math.sin(a),
        gy=g_normal if dim == 2 else 0.0,
        gz=0.0 if dim == 2 else g_normal,
    )


def effective_relaxation(num: Numerics) -> float:
    """The factor on the Poisson source term (eq. 6) a run uses: relaxation, times
    (dt / relaxation_reference_dt_s)^2 when dt is the smaller.

    Why: the source is relaxation rho (n0 - n*) / (dt^2 n0), so a fixed factor makes the
    pressure that a density error (particle disorder: always there) produces grow as 1/dt^2
    and its velocity kick as 1/dt; at dt = 1e-5 s the l0 = 0.5 mm droplet sheds 10-25 of its
    72 particles and slides 18 % slower (README "Time step"). Scaled, the stiffness is the
    reference step's at every smaller dt and that droplet stays whole, within its scatter of
    the dt = 5e-5 s velocity. At dt >= the reference step the factor is the textbook's per step
    (a larger one would stiffen the large steps the stability limits were measured with); a
    step retry's sub-steps keep the run's factor. Default 0: the paper's scheme, unscaled."""
    ref = num.relaxation_reference_dt_s
    if ref > 0.0 and num.dt_s < ref:
        return num.relaxation * (num.dt_s / ref) ** 2
    return num.relaxation


def capillary_limit_s(l0_m, physics=Physics()):
    """CAPILLARY_SAFETY times Brackbill's sqrt(rho l0^3 / (2 pi sigma)) (stability_limits);
    plain arithmetic, so a Snakefile can ask it without loading the solver."""
    return CAPILLARY_SAFETY * math.sqrt(
        physics.rho_kg_m3 * l0_m ** 3 / (2.0 * math.pi * max(physics.sigma_n_m, 1e-300)))


def stability_limits(p: Params, z_max: float) -> dict:
    """Time-step limits (s) for the explicit parts of the step.

    capillary: CAPILLARY_SAFETY times Brackbill's sqrt(rho l0^3 / (2 pi sigma))
    for surface tension resolved at l0 (measured with this solver: droplets at
    l0 = 0.2, 0.5 and 1.0 mm ran at 0.6 times Brackbill's value and diverged
    at 0.7, see README "Time-step limits"); viscous: explicit diffusion with the MPS Laplacian,
    dt < lambda0 n0 / (4 d nu sum w) = lambda0 / (4 d nu) (sum w = n0);
    friction (explicit treatment only): dt * gamma_max < 1, gamma the eq. 16
    rate at the wall table's largest Z, so the velocity never changes sign.
    """
    from . import kernels
    ph = p.physics
    d = derive(p)
    out = {
        "capillary": capillary_limit_s(p.l0_m, ph),
        "viscous": d.lambda0_m2 / (4.0 * kernels.check_dim(p.dim) * ph.nu_m2_s),
    }
    gamma = d.friction_per_z_1_s * z_max
    out["friction_explicit"] = math.inf if gamma == 0 else 1.0 / gamma
    return out


def check_count(name, value, lo, note=""):
    """Raise ParameterError unless value is an integer (not a bool) >= lo: a count, a seed."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
        raise ParameterError(f"{name} = {value!r} is outside its valid range: an integer >= {lo}{note}")


# A seed is written as a signed 64-bit netCDF attribute: 0 .. 2**63 - 1
SEED_MAX = 2 ** 63 - 1


def check_seed(value):
    """Raise ParameterError unless value is an integer seed in [0, SEED_MAX]."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Integral)
            or not 0 <= value <= SEED_MAX):
        raise ParameterError(f"seed = {value!r} is outside its valid range: an integer 0 .. 2**63 - 1")


def check_run_times(t_end_s, dt_s, sample_dt_s):
    """t_end, and the sample interval, each at least one step dt: a run shorter than a step
    takes none, a sample interval shorter than one is not what the samples are."""
    _check_range("t_end", t_end_s, lo=0.0, lo_open=True, unit=" s")
    if t_end_s < dt_s * (1 - 1e-9):
        raise ParameterError(f"t_end = {t_end_s!r} s is outside its valid range: at least one "
                             f"step, dt = {dt_s:g} s")
    _check_range("sample_dt", sample_dt_s, lo=0.0, lo_open=True, hi=t_end_s, unit=" s")
    if sample_dt_s < dt_s * (1 - 1e-9):
        raise ParameterError(f"sample_dt = {sample_dt_s!r} s is outside its valid range: at least "
                             f"one step, dt = {dt_s:g} s (samples are taken between steps)")


def check_frame_interval(frame_dt_s, dt_s, t_end_s):
    """The flow's picture frames (mps.frames), every frame_dt_s from t = 0: at least one step
    (frames are taken between steps), at most the run (past t_end only the frame at t = 0
    would be kept, a picture of the empty slope)."""
    _check_range("frame_dt", frame_dt_s, lo=dt_s * (1 - 1e-9), hi=t_end_s * (1 + 1e-9), unit=" s")


def _check_range(name, value, lo=None, hi=None, lo_open=False, hi_open=False, unit=""):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        # e.g. a config value that YAML read as a string ('0.7' from --config a={b: 0.7})
        raise ParameterError(f"{name} = {value!r} must be a number, not {type(value).__name__}")
    bad = not math.isfinite(value)
    if not bad and lo is not None:
        bad = value <= lo if lo_open else value < lo
    if not bad and hi is not None:
        bad = value >= hi if hi_open else value > hi
    if bad:
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        rng = f"{'(' if lo_open or lo is None else '['}{lo_s}, {hi_s}{')' if hi_open or hi is None else ']'}"
        raise ParameterError(f"{name} = {value!r}{unit} is outside its valid range {rng}{unit}")


check_range = _check_range  # for the scenes and the API: the same checks, the same words


def validate(p: Params, z_max: float | None = None) -> None:
    """Raise ParameterError naming the first parameter outside its range."""
    ph, num = p.physics, p.numerics
    from .kernels import check_dim
    check_dim(p.dim)
    _check_range("l0", p.l0_m * 1e3, lo=0.0, lo_open=True, hi=100.0, unit=" mm")
    _check_range("k", ph.k, lo=0.0)
    _check_range("angle", ph.angle_deg, lo=0.0, hi=90.0, unit=" deg")
    _check_range("theta", ph.theta_deg, lo=0.0, hi=180.0, unit=" deg")
    _check_range("rho", ph.rho_kg_m3, lo=0.0, lo_open=True)
    _check_range("nu", ph.nu_m2_s, lo=0.0)
    _check_range("sigma", ph.sigma_n_m, lo=0.0)
    _check_range("g", ph.g_m_s2, lo=0.0)
    _check_range("dt", num.dt_s, lo=0.0, lo_open=True, unit=" s")
    _check_range("beta", num.beta, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    _check_range("re", num.re, lo=1.0, hi=6.0, lo_open=True)
    _check_range("re_grad", num.re_grad, lo=1.0, hi=num.re, lo_open=True)
    # h = re: the wall is out of every neighbour's reach (Z = 0), and eq. 13 has no wall
    _check_range("h_wall", num.h_wall, lo=0.0, hi=num.re, lo_open=True, hi_open=True)
    _check_range("collision_distance", num.collision_distance, lo=0.0, hi=1.0)
    _check_range("restitution", num.restitution, lo=0.0, hi=1.0)
    _check_range("compressibility", num.compressibility_1_pa, lo=0.0)
    _check_range("relaxation", num.relaxation, lo=0.0, hi=1.0, lo_open=True)
    _check_range("relaxation_reference_dt", num.relaxation_reference_dt_s, lo=0.0, unit=" s")
    _check_range("cg_tol", num.cg_tol, lo=0.0, hi=1.0, lo_open=True, hi_open=True)
    check_count("cg_max_iter", num.cg_max_iter, 1)
    _check_range("ssor_omega", num.ssor_omega, lo=0.0, hi=2.0, lo_open=True, hi_open=True)
    check_count("multilevel_min_rows", num.multilevel_min_rows, 0, " (0: never)")
    check_count("deflation_min_rows", num.deflation_min_rows, 0, " (0: never)")
    check_count("deflation_agg_rows", num.deflation_agg_rows, 1)
    _check_range("skin", num.skin, lo=0.0, hi=2.0, lo_open=True)
    _check_range("max_step_l0", num.max_step_l0, lo=0.0, lo_open=True)
    if (not isinstance(num.step_retries, int) or isinstance(num.step_retries, bool)
            or not 0 <= num.step_retries <= MAX_STEP_RETRIES):
        raise ParameterError(f"step_retries = {num.step_retries!r} is outside its valid range: an "
                             f"integer 0 .. {MAX_STEP_RETRIES} (0: no retry)")
    check_count("threads", num.threads, 1)
    for f in dataclasses.fields(Numerics):  # every switch: a string "false" would read as true
        flag = getattr(num, f.name)
        if f.type in (bool, "bool") and not isinstance(flag, (bool, np.bool_)):
            raise ParameterError(f"{f.name} = {flag!r} is outside its valid range: true or false")
    if num.check_dt:
        if z_max is None:
            from .wall import wall_z_direct
            # particles sit at >= h after every step (eq. 13): Z(h) is the largest seen
            z_max = wall_z_direct(num.h_wall, num.re, p.dim)
        lim = stability_limits(p, z_max)
        if num.relaxation_reference_dt_s > lim["capillary"]:
            # its stiffness is that of a step this l0 cannot take: too soft (0.07 mm, 5e-5 s
            # as the reference at dt = 1e-5 s: diverged within 0.02 s)
            raise ParameterError(
                f"relaxation_reference_dt = {num.relaxation_reference_dt_s:.4g} s is outside its "
                f"valid range [0, {lim['capillary']:.4g}] s: past the capillary stability limit at "
                f"l0 = {p.l0_m * 1e3:g} mm, so its stiffness is a step's this l0 cannot take "
                f"(give this l0's own stable step, or 0; or {UNSTABLE_DT_SWITCH} to run it anyway)")
        names = ["capillary", "viscous"] + ([] if num.implicit_friction else ["friction_explicit"])
        for name in names:
            if num.dt_s > lim[name]:
                raise ParameterError(
                    f"dt = {num.dt_s:.4g} s is outside its valid range (0, {lim[name]:.4g}] s: "
                    f"past the {name} stability limit at l0 = {p.l0_m * 1e3:g} mm "
                    f"(give a smaller dt, or {UNSTABLE_DT_SWITCH} to run it anyway)"
                )


# Run-level defaults of the API and the study (the schema's top-level run keys
# agree with these; tests/test_study.py checks it). The paper slides every droplet
# for 2 s; its reference droplet (l0 = 0.2 mm, alpha = 50 deg) reaches 0.47 m/s.
T_END_S = 2.0
SAMPLE_DT_S = 0.005
TERMINAL_WINDOW_S = 0.5


def terminal_window(window_s, t_end_s):
    """The terminal-velocity window a run takes: the one asked for, at most half the run (a
    droplet's first half is its start, not its terminal state)."""
    return min(window_s, 0.5 * t_end_s)

U_F_REFERENCE_M_S = 0.47
ALPHA_REFERENCE_DEG = Physics.angle_deg
# the water flow (paper 4): the measurement line 500 mm down the slope; the inlet
# (mps/scenes/flow.py): 4 ports, no creation closer than 1 l0 to a particle
FLOW_LINE_MM = 500.0
FLOW_SAMPLE_DT_S = 0.01
# the interval of a run's ParaView frames (--vtk): a droplet's 2 s in 200 frames, a flow's in 100
VTK_DT_DROPLET_S = 0.01
VTK_DT_FLOW_S = 0.02
FLOW_PORTS = 4
# The threaded step pays from this many particles (README "Threads"; mps/simulation.py);
# in 3D from fewer: a 3D particle has about four times the pairs (re = 3.1 l0 in a sphere),
# which amortise the threaded step's fixed cost sooner (measured 2026-12-24: 2 threads /
# serial 1.04 at 463 particles, 1.33 at 905, 1.31 at 2,145; 2D 0.82 at 1,071, 1.06 at 3,217).
PAR_MIN_PARTICLES = 3000
PAR_MIN_PARTICLES_3D = 900
# A flow holds at most about Q / l0^2 x this many seconds of inflow alive (measured: the
# 2 s reference at l0 = 0.2 mm, 500 mm^2/s held up to 16,450 particles, 1.3 s of inflow):
# what the study's rules go by to give a flow job threads (mps.study.flow_threads).
FLOW_ALIVE_S = 1.3
FLOW_CLEARANCE_L0 = 1.0
DT_S = Numerics.dt_s
RE_L0 = Numerics.re
