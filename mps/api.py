"""Python API: the runs the CLI offers, as functions returning xarray Datasets.

A facade: it validates the inputs, builds the scene and runs it; the Datasets are
built in mps.datasets.

Units at this edge are the paper's: l0 in mm, angles in degrees, inflow in
mm^2/s; everything inside is SI.
"""

import functools
import math

import numpy as np

from . import kernels
from . import params as P
from .datasets import (  # noqa: F401  (FLOW_SAMPLE_FIELDS, terminal_velocity: part of the API)
    FLOW_SAMPLE_FIELDS,
    droplet_dataset,
    flow_dataset,
    main_cluster_k,
    terminal_velocity,
)
from .provenance import check_writable
from .scenes.droplet import droplet_positions, droplet_positions_3d, lattice_volume_note, lattice_volume_ratio
from .simulation import Simulation
from .variables import describe
from .wall import flat_wall, plane_wall, wall_fwet_direct, wall_z_direct

U_F_REFERENCE_M_S = P.U_F_REFERENCE_M_S      # paper: terminal velocity at l0 = 0.2 mm, alpha = 50 deg
ALPHA_REFERENCE_DEG = P.ALPHA_REFERENCE_DEG
_PH, _NU = P.Physics, P.Numerics               # the defaults of every argument below


K_MODELS = ("constant", "size")


def _plain(value):
    """A numpy scalar or 0-d array as the Python number it holds (np.float32(15) -> 15.0,
    np.int64(333) -> 333, np.array(0.5) -> 0.5, np.False_ -> False), a Fraction or a Decimal
    as its float (a notebook's exact numbers; the range checks then see a float); anything
    else as it is."""
    from decimal import Decimal
    from fractions import Fraction
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "biuf":
        value = value[()]
    if isinstance(value, (Fraction, Decimal)):
        return float(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def plain_numbers(f):
    """The API's entries take numpy scalars (from a pandas or numpy table of parameters)
    as the numbers they are: the checks and the netCDF attributes see Python numbers (an
    np.int64 k was refused as "not a number", an np.False_ switch ran and could not be saved)."""
    @functools.wraps(f)
    def entry(*args, **kwargs):
        return f(*map(_plain, args), **{key: _plain(v) for key, v in kwargs.items()})
    return entry


def _short(value):
    """A call's argument for the `command` attribute: arrays by their shape, the rest by repr
    (cut at 80 characters)."""
    if isinstance(value, np.ndarray):
        return f"<array {value.shape}>"
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def records_call(f):
    """The Dataset an API run returns keeps the call that made it as its `command` attribute
    (the CLI writes its own command line there instead), in the form
    mps.run_droplet(l0_mm=0.5, k=19, ...): the arguments given, the numerics flattened.
    A keyword that is neither an argument nor a Numerics field is refused first, with the
    closest names (run_flow(..., inflow=333) had read "unknown parameter 'inflow'")."""
    import inspect
    sig = inspect.signature(f)
    names = [n for n, q in sig.parameters.items() if q.kind is not q.VAR_KEYWORD]
    # the Params fields a function takes through **numerics (constants takes none)
    takes_fields = any(q.kind is q.VAR_KEYWORD for q in sig.parameters.values())
    # l0_m is the run's own (from l0_mm): given as well, it replaced l0_mm in Params while
    # the scene and the k map kept l0_mm (a flow at 2 mm fed as at 1 mm)
    fields = P.parameter_names() - RUN_OWN_FIELDS if takes_fields else set()

    @functools.wraps(f)
    def entry(*args, **kwargs):
        _check_keywords(f.__name__, kwargs, names, fields)
        try:
            given = sig.bind_partial(*map(_plain, args),
                                     **{key: _plain(v) for key, v in kwargs.items()}).arguments
        except TypeError as e:          # too many positional arguments, or one given twice
            raise P.ParameterError(f"{f.__name__}: {e}") from None
        _check_types(f.__name__, sig, given)
        ds = f(*args, **kwargs)
        if hasattr(ds, "attrs") and "command" not in ds.attrs:
            extra = given.pop("numerics", {})
            parts = [f"{key}={_short(v)}" for key, v in list(given.items()) + list(extra.items())]
            ds.attrs["command"] = f"mps.{f.__name__}({', '.join(parts)})"
        return ds
    return entry


def _is_number(v):
    """An int or a float (not a bool) that a float holds: 10**400 had raised OverflowError."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        float(v)
    except OverflowError:
        return False
    return True


def _is_path(v):
    import os
    return isinstance(v, (str, os.PathLike))


def _numbers(v, count=None):
    """v is a sequence (not a string) of numbers, of `count` of them if given."""
    try:
        items = list(v)
    except TypeError:
        return False
    return (not isinstance(v, (str, bytes)) and all(_is_number(_plain(x)) for x in items)
            and (count is None or len(items) == count))


# what the arguments without a telling default take (None: also None)
_TAKES = {
    "l0_mm": ("a number", _is_number), "inflow_mm2_s": ("a number", _is_number),
    "progress": ("True, False or 'auto'", lambda v: isinstance(v, bool) or v == "auto"),
    "k": ("a number (or None with k_model = 'size')", lambda v: v is None or _is_number(v)),
    "seed": ("an integer", lambda v: isinstance(v, int) and not isinstance(v, bool)),
    "inlet_velocity_m_s": ("a number or None", lambda v: v is None or _is_number(v)),
    "inlet_droplet_diameter_mm": ("a number or None", lambda v: v is None or _is_number(v)),
    "frame_dt_s": ("a number or None", lambda v: v is None or _is_number(v)),
    "vtk_dir": ("a directory path or None", lambda v: v is None or _is_path(v)),
    "k_map": ("a netCDF path, an mps.k_map.KMap or None",
              lambda v: v is None or _is_path(v) or type(v).__name__ == "KMap"),
    "positions": ("an (N, dim) array of numbers or None",
                  lambda v: v is None or (not isinstance(v, (str, bytes))
                                          and np.asarray(v).dtype.kind in "iuf")),
    "snapshot_times_s": ("a number or a sequence of numbers", lambda v: _is_number(v) or _numbers(v)),
    "frame_x_range_mm": ("(lo, hi) in mm or None", lambda v: v is None or _numbers(v, 2)),
}


def _check_types(function, sig, given):
    """Each argument of the kind its default (or _TAKES) says, before any work: a string
    perturb_l0 or snapshot time had raised a TypeError deep inside, and 'no' as a switch ran
    as True. The numerics keywords by their Numerics / Physics fields' defaults."""
    import dataclasses

    def refuse(name, what, v):
        raise P.ParameterError(f"{function}: {name} = {v!r} must be {what}")

    def check(name, default, v):
        if name in _TAKES:
            what, ok = _TAKES[name]
            if not ok(v):
                refuse(name, what, v)
        elif isinstance(default, bool):
            if not isinstance(v, bool):
                refuse(name, "True or False", v)
        elif _is_number(default):
            if not _is_number(v):
                refuse(name, "a number", v)
        elif isinstance(default, str) and not isinstance(v, str):
            refuse(name, "a string", v)
    for name, v in given.items():
        if name == "numerics":
            defaults = {fl.name: fl.default for cls in (P.Physics, P.Numerics)
                        for fl in dataclasses.fields(cls)}
            defaults["dim"] = 2
            for key, value in v.items():
                check(key, defaults.get(key), _plain(value))
        else:
            check(name, sig.parameters[name].default, v)


def _check_vtk(vtk_dir, vtk_dt_s, default_s, dt_s):
    """The ParaView frames' settings of a run: vtk_dt_s other than its default without vtk_dir
    would be ignored (refused, as the command line refuses --vtk-dt without --vtk); with
    vtk_dir, at least one step apart, and a directory that can be written (a file or a
    device there: refused, not an OSError)."""
    if vtk_dir is None:
        if vtk_dt_s != default_s:
            raise P.ParameterError(f"vtk_dt_s = {vtk_dt_s!r} s is the interval of the vtk_dir "
                                   "frames: give vtk_dir with it")
        return
    P.check_range("vtk_dt", vtk_dt_s, lo=dt_s * (1 - 1e-9), unit=" s")
    check_writable(vtk_dir, "directory")


# Params fields that a run sets from its own arguments, refused as extra keywords
RUN_OWN_FIELDS = frozenset({"l0_m"})


def _check_keywords(function, kwargs, names, fields):
    import difflib
    for key in kwargs:
        if key in RUN_OWN_FIELDS and key not in names:
            raise P.ParameterError(f"{function}: {key} is the run's own spacing, set from l0_mm: "
                                   f"give l0_mm (in mm) alone")
        if key not in names and key not in fields:
            # each name once: k, angle_deg, ... are both arguments and Params fields
            near = difflib.get_close_matches(key, list(dict.fromkeys(names + sorted(fields))),
                                             n=3, cutoff=0.5)
            hint = f"; did you mean {' or '.join(near)}?" if near else ""
            raise P.ParameterError(f"{function}: unknown parameter '{key}'{hint}")


def roughness(k_model, k, k_map, l0_mm, extrapolate=False):
    """(k for Params, the solver's size table or None, attributes) of a roughness model.

    constant: the paper's one k for every particle (k required). size: each particle's k
    from the size of its cluster (mps.roughness) in the calibration map k_map (a path, a
    KMap, or None for the archive's results/tables/k_map.nc); k must then be None and
    Params.k is the largest k of the run's table (what the explicit-friction limit needs)."""
    if k_model not in K_MODELS:
        raise P.ParameterError(f"k_model = {k_model!r} is outside its valid range {K_MODELS}")
    if k_model == "constant":
        if k is None:
            raise P.ParameterError("k is required with k_model = 'constant'")
        if k_map is not None or extrapolate:
            # the size model's inputs would be ignored: say so rather than run without them
            raise P.ParameterError("k_map and k_map_extrapolate are the size model's: give "
                                   "k_model = 'size' with them")
        return k, None, {"k_model": "constant"}
    if k is not None:
        raise P.ParameterError("k is taken from the k map with k_model = 'size': pass k=None (no --k)")
    from .k_map import KMap
    kmap = k_map if isinstance(k_map, KMap) else KMap.from_file(k_map)
    table = kmap.size_table(l0_mm, extrapolate=extrapolate)
    attrs = {"k_model": "size", "k_map_file": kmap.source, "k_map_extrapolate": int(bool(extrapolate)),
             "k_map_nodes": "; ".join(f"N={int(round(math.exp(a)))}: k={b:.6g}"
                                      for a, b in zip(table[0], table[2], strict=True))}
    return float(table[2].max()), table, attrs


@plain_numbers
def make_params(l0_mm, k=_PH.k, angle_deg=_PH.angle_deg, dt_s=_NU.dt_s, theta_deg=_PH.theta_deg, dim=2,
                **numerics):
    """Params from the paper's units; unknown keywords raise ParameterError. dim: 2 (the
    paper) or 3 (docs/design.md §5); checked by params.validate."""
    for name, value in (("l0", l0_mm), ("k", k), ("angle", angle_deg), ("dt", dt_s),
                        ("theta", theta_deg)):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise P.ParameterError(f"{name} must be a number, got {value!r}")
    p = P.Params(l0_m=float(l0_mm) * 1e-3)
    if dim != 2:  # a 2D Params as it always was
        p = p.replace(dim=dim)
    return p.replace(k=float(k), angle_deg=float(angle_deg), dt_s=float(dt_s),
                     theta_deg=float(theta_deg), **numerics)


@records_call
@plain_numbers
def constants(l0_mm=1.0, re=_NU.re, re_grad=_NU.re_grad, h_wall=_NU.h_wall, sigma_n_m=_PH.sigma_n_m,
              theta_deg=_PH.theta_deg, u_f_m_s=U_F_REFERENCE_M_S, angle_deg=ALPHA_REFERENCE_DEG,
              g_m_s2=_PH.g_m_s2, nu_m2_s=_PH.nu_m2_s, dim=2):
    """The solver's own constants, and the Mode C coefficient of eq. 18-19.

    Keys: n0, n0_grad, lambda0_l0sq (lambda0 / l0^2), lattice_sum_S_l0cube (S / l0^3),
    c_ff_n_m3, c_fs_n_m3 (at l0_mm), resting_distance_l0, wall_z_rest (Z at the
    resting distance), wall_fwet_rest (wettability force at rest / (C_fs l0^2)),
    mode_c_coefficient (k / l0_mm^2 from eq. 18) and its inputs.

    dim = 3 (docs/design.md §5): the same constants on the simple cubic lattice and a plane
    wall, with a leading key "dim": 3; Kondo's coefficient is then per unit area,
    C_ff = 2 sigma l0^2 / S in N/m^2 (keys c_ff_n_m2, c_fs_n_m2), and eq. 18 has
    d = 3. dim = 2 (the default) returns exactly the 2D dict. Other dims raise
    ParameterError.
    """
    dim = kernels.check_dim(dim)
    # the ranges params.validate gives these (re, re_grad, h_wall, theta, angle, sigma, g), and
    # > 0 where eq. 18 divides (nu, u_f); l0 from 1 nm (below it l0^3 underflows)
    P.check_range("l0", l0_mm, lo=1e-6, hi=100.0, unit=" mm")
    P.check_range("re", re, lo=1.0, hi=6.0, lo_open=True)
    P.check_range("re_grad", re_grad, lo=1.0, hi=re, lo_open=True)
    P.check_range("h_wall", h_wall, lo=0.0, hi=re, lo_open=True, hi_open=True)
    P.check_range("theta", theta_deg, lo=0.0, hi=180.0, unit=" deg")
    P.check_range("angle", angle_deg, lo=0.0, hi=90.0, unit=" deg")
    P.check_range("sigma", sigma_n_m, lo=0.0, unit=" N/m")
    P.check_range("g", g_m_s2, lo=0.0, unit=" m/s^2")
    P.check_range("nu", nu_m2_s, lo=0.0, lo_open=True, unit=" m^2/s")
    P.check_range("u_f", u_f_m_s, lo=0.0, lo_open=True, unit=" m/s")
    l0 = l0_mm * 1e-3
    n0 = kernels.lattice_n0(re, dim)
    lam = kernels.lattice_lambda0(re, dim)
    s = kernels.surface_tension_lattice_sum(re, dim)
    # Kondo: 2 sigma l0^(d-1) = C S over one lattice cell of the cut (kernels docstring)
    c_ff = 2.0 * sigma_n_m * l0 ** (dim - 1) / (s * l0 ** 3)
    unit = "n_m3" if dim == 2 else "n_m2"
    z_rest = wall_z_direct(h_wall, re, dim)
    # eq. 18: k = g sin(alpha) n0 lambda0 / (4 d nu u_f Z(r_w)), lambda0 = lam l0^2.
    # Eq. 17 balances accelerations (eq. 16's wall term and g), so the particle
    # mass (rho l0^d) cancels and only d changes between 2D and 3D.
    coef_si = g_m_s2 * math.sin(math.radians(angle_deg)) * n0 * lam / (
        4 * dim * nu_m2_s * u_f_m_s * z_rest)
    return {
        **({} if dim == 2 else {"dim": dim}),
        "l0_mm": l0_mm,
        "re": re,
        "re_grad": re_grad,
        "n0": n0,
        "n0_grad": kernels.lattice_n0(re_grad, dim),
        "lambda0_l0sq": lam,
        "lambda0_grad_l0sq": kernels.lattice_lambda0(re_grad, dim),
        "lattice_sum_S_l0cube": s,
        f"c_ff_{unit}": c_ff,
        f"c_fs_{unit}": c_ff * (1 + math.cos(math.radians(theta_deg))) / 2,
        "resting_distance_l0": h_wall,
        "wall_z_rest": z_rest,
        "wall_fwet_rest": wall_fwet_direct(h_wall, re, dim),
        "mode_c_coefficient": coef_si * 1e-6,   # k / l0^2 with l0 in mm
        "mode_c_inputs": {"u_f_m_s": u_f_m_s, "angle_deg": angle_deg, "g_m_s2": g_m_s2,
                          "nu_m2_s": nu_m2_s},
    }


def _frame_steps(dt, intervals):
    """(steps between frames, [steps of each output]) for outputs every intervals[name]
    seconds; ParameterError unless each is a multiple of the smallest (one frame clock)."""
    every = {name: max(1, int(round(d / dt))) for name, d in intervals.items()}
    base = min(every.values())
    if any(e % base for e in every.values()):
        given = ", ".join(f"{name} = {d:g} s" for name, d in intervals.items())
        raise P.ParameterError(f"frame intervals {given} are outside their valid range: each must "
                               "be a multiple of the smallest")
    return base, list(every.values())


def _frame_callback(sim, outputs):
    """One on_frame for several (callback, dt_s) outputs: called every min(dt_s) of
    simulated time, each output at the frames on (a multiple of) its own dt_s."""
    dt = sim.cfg.dt
    base, every = _frame_steps(dt, {f"output {i}": d for i, (_f, d) in enumerate(outputs)})

    def on_frame(s, time_s):
        step = int(round(time_s / dt))
        for (f, _d), e in zip(outputs, every, strict=True):
            if step % e == 0:
                f(s, time_s)
    return on_frame, base * dt


def _run_with_outputs(sim, label, t_end_s, sample_dt_s, progress, vtk_dir, vtk_dt_s, snaps=(),
                      frames=None, frame_dt_s=None):
    """sim.run with the progress bar ("auto": on a terminal), the ParaView series and a
    FrameRecorder (`frames`, every frame_dt_s)."""
    bar = None
    if progress:
        from .progress import Progress
        bar = Progress(round(t_end_s / sim.cfg.dt), label=label,
                       enabled=None if progress == "auto" else bool(progress))
    writer = None
    outputs = []
    # the intervals checked before anything is written (names as the API's keywords)
    intervals = {**({"vtk_dt_s": vtk_dt_s} if vtk_dir is not None else {}),
                 **({"frame_dt_s": frame_dt_s} if frames is not None else {})}
    if intervals:
        _frame_steps(sim.cfg.dt, intervals)
    if vtk_dir is not None:
        from .vtk import VTKSeries
        writer = VTKSeries(vtk_dir)
        outputs.append((writer.frame, vtk_dt_s))
    if frames is not None:
        outputs.append((frames.frame, frame_dt_s))
    on_frame, every_s = _frame_callback(sim, outputs) if outputs else (None, None)
    try:
        result = sim.run(t_end_s, sample_dt_s, progress=bar, on_frame=on_frame,
                         frame_dt_s=every_s, snapshot_times_s=snaps)
    except BaseException:
        if writer is not None:
            writer.discard()        # an unfinished run leaves no frames (Ctrl-C, an error)
        raise
    finally:
        if bar is not None:
            bar.close()
    if writer is not None:
        writer.close()
    return result


@records_call
@plain_numbers
def run_droplet(l0_mm, k, angle_deg=ALPHA_REFERENCE_DEG, t_end_s=P.T_END_S, dt_s=_NU.dt_s,
                theta_deg=_PH.theta_deg, sample_dt_s=P.SAMPLE_DT_S, terminal_window_s=P.TERMINAL_WINDOW_S,
                progress=False, vtk_dir=None,
                vtk_dt_s=P.VTK_DT_DROPLET_S, positions=None, snapshot_times_s=(), perturb_l0=0.0, seed=0,
                diameter_mm=P.DROPLET_DIAMETER_MM, k_model="constant", k_map=None, dim=2,
                k_map_extrapolate=False, **numerics):
    """Simulate one droplet on the slope; returns an xarray Dataset.

    dim: 2 (the paper) or 3 (docs/design.md §5.1): a sphere of diameter_mm on the plane z = 0, the
      slope along x (mps.scenes.droplet.droplet_positions_3d: N = round(pi D^3 / (6 l0^3))),
      positions (N, 3), the time series' vy / cy across the slope and vz / cz normal to it,
      snapshots with snapshot_z and snapshot_vz; threads as in 2D (the threaded step from
      PAR_MIN_PARTICLES_3D = 900 particles: README "Three dimensions: threads").

    diameter_mm: the droplet's diameter (default 4.8 mm, Table 2's counts); N, layout and
      tie rules as for 4.8 mm (mps.scenes.droplet).
    positions: optional (N, 2) start in metres (default: the Table 2 layout of diameter_mm).
    snapshot_times_s: times at which particle positions and velocities are kept
      (variables snapshot_x, snapshot_y, snapshot_vx, snapshot_vy; dims snapshot, particle),
      e.g. (1.0,) for the droplet shapes of Fig. 4.
    perturb_l0, seed: displace every start position by a uniform random vector of up to
      perturb_l0 * l0 in each direction, drawn from numpy's default_rng(seed) (for
      repeating a bistable case with perturbed starts; 0 = the exact layout).
    k_model, k_map: "constant" (the paper's one k) or "size" (k by cluster size from the
      map k_map, k=None; see `roughness`); k_map_extrapolate: with "size", an l0 outside
      the map's range takes its nearest end's k (default: refused).
    numerics: any Numerics field (collision=False, implicit_friction=False, ...).
    """
    if dim == 3 and k_model == "size":
        # the map's k_opt(l0, D) and its sizes D_eq = sqrt(4 N l0^2 / pi) are 2D droplets'
        raise P.ParameterError("k_model = 'size' is outside its valid range for dim = 3: the k map "
                               "is calibrated on 2D droplets (use k_model = 'constant' in 3D)")
    k, k_table, k_attrs = roughness(k_model, k, k_map, l0_mm, extrapolate=k_map_extrapolate)
    p = make_params(l0_mm, k, angle_deg, dt_s, theta_deg, dim=dim, **numerics)
    P.validate(p)
    three = p.dim == 3
    ctx = "droplet3d" if three else None
    P.check_run_times(t_end_s, dt_s, sample_dt_s)
    P.check_range("terminal_window", terminal_window_s, lo=0.0, lo_open=True, unit=" s")
    P.check_seed(seed)
    if not 0.0 <= perturb_l0 <= 0.3:
        raise P.ParameterError(f"perturb = {perturb_l0!r} l0 is outside its valid range [0, 0.3] l0")
    if isinstance(snapshot_times_s, (int, float)):
        snapshot_times_s = (snapshot_times_s,)       # one time given as a number
    snaps = sorted({float(t) for t in snapshot_times_s})     # each time once
    if snaps and not (0.0 <= snaps[0] and snaps[-1] <= t_end_s):
        raise P.ParameterError(f"snapshot times {snaps} must lie within [0, t_end = {t_end_s}] s")
    if not (isinstance(diameter_mm, (int, float)) and not isinstance(diameter_mm, bool)
            and math.isfinite(diameter_mm) and diameter_mm > 0):
        raise P.ParameterError(f"diameter = {diameter_mm!r} mm is outside its valid range (0, inf) mm")
    layout = droplet_positions_3d if three else droplet_positions
    pos0 = (layout(p.l0_m, diameter_mm * 1e-3) if positions is None
            else np.asarray(positions, float))
    if pos0.ndim != 2 or pos0.shape[0] < 1 or pos0.shape[1] != p.dim or not np.isfinite(pos0).all():
        raise P.ParameterError(f"positions: an (N, {p.dim}) array of finite coordinates in m with "
                               f"N >= 1 is needed (got shape {pos0.shape})")
    if positions is not None:
        # the wall is the plane of the last coordinate = 0: a particle below it starts inside
        # the wall (the run diverged at its first step); two at one spot have no direction
        if pos0[:, -1].min() < 0.0:
            raise P.ParameterError(f"positions: {int((pos0[:, -1] < 0).sum())} particle(s) below the "
                                   f"wall (last coordinate < 0, lowest {pos0[:, -1].min():.3g} m): "
                                   "give heights >= 0 (the resting height is l0)")
        if len(np.unique(pos0, axis=0)) < len(pos0):
            raise P.ParameterError(f"positions: {len(pos0) - len(np.unique(pos0, axis=0))} particle(s) "
                                   "at the same spot as another: give distinct positions")
    _check_vtk(vtk_dir, vtk_dt_s, P.VTK_DT_DROPLET_S, dt_s)
    if perturb_l0 > 0.0:
        rng = np.random.default_rng(seed)
        pos0 = pos0 + rng.uniform(-perturb_l0, perturb_l0, size=pos0.shape) * p.l0_m
        pos0[:, -1] = np.maximum(pos0[:, -1], p.l0_m)  # never start below the resting height
    if three:
        segments = plane_wall()   # the plane z = 0: no ends
    else:
        # One segment, long enough for the run: sliding at a free-fall bound.
        reach = 0.5 * p.physics.g_m_s2 * t_end_s ** 2 + 0.1
        segments = flat_wall(-0.1, reach)
    sim = Simulation(p, pos0, segments, k_table=k_table)
    times, rows, snapshots = _run_with_outputs(
        sim, f"droplet l0={l0_mm:g}mm k={'size' if k_table is not None else f'{k:g}'}", t_end_s,
        sample_dt_s, progress, vtk_dir, vtk_dt_s, snaps)
    ds = droplet_dataset(sim, p, times, rows, t_end_s, sample_dt_s, terminal_window_s)
    ds.attrs.update({"perturb_l0": float(perturb_l0), "seed": int(seed),
                     "diameter_mm": float(diameter_mm),
                     "start_layout": (("the Table 2 layout of diameter_mm" if not three else
                                       "the simple cubic lattice sites within the sphere of diameter_mm")
                                      if positions is None
                                      else "the caller's positions (diameter_mm not used)")})
    if seed != 0 and perturb_l0 == 0.0:
        # the seed draws only the perturbation: the file says so beside its seed attribute
        ds.attrs["seed_note"] = (f"seed {seed} without perturb_l0: the start is the exact layout, "
                                 "the same for every seed")
    if positions is None:
        # how far N = round(...) particles are from the size asked for (a 3.4 mm droplet
        # at l0 = 4.254 mm is one particle, of the 4.8 mm droplet's volume)
        ratio = float(lattice_volume_ratio(len(pos0), p.l0_m, diameter_mm * 1e-3, p.dim))
        ds.attrs["lattice_volume_ratio"] = ratio
        note = lattice_volume_note(ratio, len(pos0), p.l0_m, diameter_mm * 1e-3, p.dim)
        if note is not None:
            ds.attrs["lattice_volume_note"] = note
    if k_table is not None:
        ds.attrs.update(k_attrs)
        n_lo, n_hi = (int(round(math.exp(v))) for v in (k_table[0].min(), k_table[0].max()))
        # one k for every size (the map's reference l0: the reference k at every D) is no extrapolation
        if not n_lo <= len(pos0) <= n_hi and np.unique(k_table[1]).size > 1:
            # the solver holds a cluster past the map's sizes at the nearest node's k (roughness)
            ds.attrs["k_map_note"] = (f"the droplet's {len(pos0)} particles lie outside the map's "
                                      f"sizes at this l0 ({n_lo} .. {n_hi} particles): it slides "
                                      "with the nearest size's k, not a calibrated one")
        ds["k_main_cluster"] = ((), main_cluster_k(sim))
        describe(ds, ctx)
    if snaps:
        arr = np.array([s[1] for s in snapshots])  # (snapshot, particle, 2 dim)
        dims = ("snapshot", "particle")
        ds = ds.assign_coords(snapshot_time=("snapshot", [s[0] for s in snapshots]))
        names = (("snapshot_x", "snapshot_y", "snapshot_z", "snapshot_vx", "snapshot_vy", "snapshot_vz")
                 if three else ("snapshot_x", "snapshot_y", "snapshot_vx", "snapshot_vy"))
        for idx, name in enumerate(names):
            ds[name] = (dims, arr[:, :, idx])
        describe(ds, ctx)
    return ds


@records_call
@plain_numbers
def run_flow(l0_mm, k, inflow_mm2_s, seed, angle_deg=ALPHA_REFERENCE_DEG, t_end_s=P.T_END_S,
             line_mm=P.FLOW_LINE_MM, dt_s=_NU.dt_s, theta_deg=_PH.theta_deg, sample_dt_s=P.FLOW_SAMPLE_DT_S,
             n_ports=P.FLOW_PORTS, clearance_l0=P.FLOW_CLEARANCE_L0, inlet_velocity_m_s=None,
             progress=False, vtk_dir=None, vtk_dt_s=P.VTK_DT_FLOW_S, inlet=P.DEFAULT_INLET,
             inlet_droplet_diameter_mm=None, k_model="constant", k_map=None,
             k_map_extrapolate=False,
             frame_dt_s=None, frame_x_range_mm=None, **numerics):
    """Water flow on the slope (paper 4); returns an xarray Dataset.

    Particles are created at the inlet (see mps.scenes.flow for the families
    column / rest / film / droplet and why), the line at line_mm down the slope
    records every first crossing: time, id, x/y velocity, height, and the size
    and top height of the cluster the particle belongs to.
    inlet_velocity_m_s: None = the inlet family's own (column and droplet 0.47 m/s,
    rest 0, film Q / (layers l0)).
    inlet_droplet_diameter_mm: the droplet inlet's droplets (None: 4.8 mm,
    P.INLET_DROPLET_DIAMETER_MM); refused with another inlet.
    k_model, k_map: as for run_droplet; with "size", crossing_k is the map's k of each
    crossing's cluster size.
    frame_dt_s: keep every live particle's position and velocity every frame_dt_s (from
    t = 0) in the returned Dataset (mps.frames: frame_time, frame_x, ...), for pictures;
    frame_x_range_mm (lo, hi): only the particles inside it. None: no frames.
    """
    from .scenes.flow import FlowSimulation, validate_flow
    if numerics.get("dim", 2) != 2:
        # the flow scene (wall segment, inlet ports, line) is 2D: a 3D Params ran it to a divergence
        raise P.ParameterError(f"dim = {numerics['dim']!r}: the flow scene is 2D only")
    k, k_table, k_attrs = roughness(k_model, k, k_map, l0_mm, extrapolate=k_map_extrapolate)
    p = make_params(l0_mm, k, angle_deg, dt_s, theta_deg, **numerics)
    P.validate(p)
    P.check_seed(seed)
    P.check_run_times(t_end_s, dt_s, sample_dt_s)
    if inlet_droplet_diameter_mm is None:
        inlet_droplet_diameter_mm = P.INLET_DROPLET_DIAMETER_MM     # the droplet inlet's default
    elif inlet != "droplet":
        # the droplet inlet's size would be ignored by any other inlet: say so
        raise P.ParameterError(f"inlet_droplet_diameter_mm is the droplet inlet's: give inlet = "
                               f"'droplet' with it (the inlet is {inlet!r})")
    if n_ports != P.FLOW_PORTS and inlet not in P.PORTED_INLETS:
        # as the command line (--ports): the film and droplet inlets would ignore it
        raise P.ParameterError(f"n_ports is the {' and '.join(P.PORTED_INLETS)} inlets': the "
                               f"{inlet} inlet creates at one place (--ports: leave it at "
                               f"{P.FLOW_PORTS})")
    validate_flow(l0_mm, inflow_mm2_s, line_mm, n_ports, clearance_l0, t_end_s, inlet,
                  inlet_droplet_diameter_mm, inlet_velocity_m_s, angle_deg=angle_deg)
    _check_vtk(vtk_dir, vtk_dt_s, P.VTK_DT_FLOW_S, dt_s)
    if frame_dt_s is not None:
        P.check_frame_interval(frame_dt_s, dt_s, t_end_s)
    if frame_x_range_mm is not None:
        if frame_dt_s is None:
            raise P.ParameterError("frame_x_range_mm selects the frames' particles: give frame_dt_s with it")
        lo_hi = [float(v) for v in frame_x_range_mm]
        if len(lo_hi) != 2 or not (all(map(math.isfinite, lo_hi)) and lo_hi[0] < lo_hi[1]):
            raise P.ParameterError(f"frame_x_range_mm = {frame_x_range_mm!r} is outside its valid range: "
                                   "(lo, hi) in mm with lo < hi")
    sim = FlowSimulation(p, p.l0_m, inflow_mm2_s * 1e-6, int(seed), t_end_s, line_mm * 1e-3,
                         n_ports=n_ports, clearance_l0=clearance_l0,
                         inlet_velocity_m_s=inlet_velocity_m_s, inlet=inlet,
                         inlet_droplet_diameter_mm=inlet_droplet_diameter_mm, k_table=k_table)
    frames = None
    if frame_dt_s is not None:
        from .frames import FrameRecorder
        frames = FrameRecorder(None if frame_x_range_mm is None
                               else [1e-3 * float(v) for v in frame_x_range_mm])
    times, rows, _ = _run_with_outputs(sim, f"flow l0={l0_mm:g}mm Q={inflow_mm2_s:g}", t_end_s,
                                       sample_dt_s, progress, vtk_dir, vtk_dt_s,
                                       frames=frames, frame_dt_s=frame_dt_s)
    ds = flow_dataset(sim, p, times, rows, l0_mm, inflow_mm2_s, seed, line_mm, t_end_s, dt_s,
                      sample_dt_s, k_table, k_attrs)
    if frames is not None:
        for name, var in frames.variables().items():
            ds[name] = var
        ds.attrs["frame_dt_s"] = float(frame_dt_s)
        ds.attrs["frame_x_range_mm"] = ("all" if frame_x_range_mm is None
                                        else [float(v) for v in frame_x_range_mm])
        describe(ds)
    return ds
