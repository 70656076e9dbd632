"""Water-flow scene (paper 4, Table 3): particles created at inflow ports at the
top of the slope, a measurement line down the slope.

Inlet design (docs/design.md §2; each choice answers one failure seen at inlets):
- Ports: a column of `n_ports` sites at x = 0, heights y = l0, 2 l0, ...
  The lowest sits at the resting distance h = l0, none below it (a particle
  created closer to the wall than h is kicked off by eq. 13). A column, not a
  single row on the wall: a one-particle film on the wall crawls at the
  single-particle terminal speed (0.084 m/s at l0 = 0.5 mm, k = 19) and
  carries at most u/l0 particles per second per row, less than the 333/s that
  83.3 mm^2/s needs there; upper ports feed particles that ride on the film
  and gather into droplets, which roll at the droplet speed.
- Clearance: a particle is created only where no particle is closer than
  `clearance_l0` * l0 (default 1.0): never inside the repulsive range of the
  potential, the cause of "ejected at high speed". A scheduled creation whose
  port is blocked takes the next clear port (cyclic order); when all are
  blocked it waits and is retried every step (counted as deferred), so the
  delivered count stays on schedule whenever the inlet can drain.
- Overflow ports (column inlet): a column of n ports carries at most n l0 u_in
  on an empty slope (one creation per port each time the last one has moved l0
  on), 940 mm^2/s for 4 ports at l0 = 0.5 mm, and less behind the droplet that
  grows at the inlet (measured: 855 of 1000 mm^2/s). The column is extended
  upward until it carries OVERFLOW_FACTOR (2) Q; the extra sites are used only
  when every drawn port is blocked (lowest clear first), so a run whose drawn
  ports never all block is exactly the plain column's (Table 3's cases have no
  overflow sites at all). The ejection band stays over the drawn ports.
- State: `inlet_state` says "ok", or "clogged" (more than 1 % of what was due
  still waits) and/or "ejects" (particles ejected anywhere on the slope;
  `inlet_ejection_x_min_mm` and `inlet_ejection_x_median_mm` say where, down the slope
  from the ports: at high inflow they are splashes hundreds of mm downstream, not the
  inlet's, docs/design.md section 2).
- Schedule: one creation every dt_in = l0^2 / Q seconds (the mean rate Q/l0^2
  particles per second; creation k is due at the step containing (k+1) dt_in),
  each at a port drawn uniformly from numpy default_rng(seed), all drawn up
  front. Same seed, same schedule.
- Initial velocity: `inlet_velocity_m_s` down the slope (default 0.47 m/s,
  the reference droplet's terminal speed): water arrives at the top of a wall
  already moving; created at rest, each particle would brake the stream it
  joins and pile up at the inlet.
Particles past the end of the slope (line + margin) or leaving the domain box
are removed and counted, never silently.
"""

import math

import numpy as np

from ..params import DEFAULT_INLET, INLET_DROPLET_DIAMETER_MM, INLETS, ParameterError
from ..simulation import Simulation
from ..timestep import C_STATUS, C_STEPS, STATUS_OK
from . import flow_compiled as F
from .droplet import droplet_positions
from .flow_inputs import validate_flow  # noqa: F401  (its home: flow_inputs; imported from here too)

U_REFERENCE_M_S = 0.47


# The overflow ports of the default (column) inlet: the column is extended upward until
# its capacity on an empty slope, (ports) l0 u_in (one creation per port each time the
# last one has moved l0 on), is OVERFLOW_FACTOR times the inflow: the droplet growing at
# the inlet blocks part of a column (4 ports at l0 = 0.5 mm: 940 mm^2/s on an empty slope,
# 855 of 1000 delivered; with the margin of 2, 999.9; docs/design.md, "Ejections and
# clogging").
OVERFLOW_FACTOR = 2.0
# A run is reported clogged when more than this fraction of what was due still waits.
CLOG_TOLERANCE = 0.01


def overflow_ports(inlet, l0_m, n_ports, inflow_m2_s, u_in_m_s):
    """Overflow ports above the column (default inlet only): none while n_ports already
    carry OVERFLOW_FACTOR Q at the creation speed, so that low inflows keep the plain column."""
    if inlet != "column" or not u_in_m_s > 0.0:
        return 0
    need = int(math.ceil(OVERFLOW_FACTOR * inflow_m2_s / (l0_m * u_in_m_s) - 1e-9))
    return max(0, need - int(n_ports))


def port_positions(l0_m, n_ports):
    return np.column_stack([np.zeros(n_ports), l0_m * (1.0 + np.arange(n_ports))])


def nusselt_film(inflow_m2_s, nu_m2_s, g_m_s2, angle_deg):
    """Thickness (m) and mean velocity (m/s) of a laminar film carrying Q on the slope
    (Nusselt): h = (3 nu Q / (g sin a))^(1/3), u = Q / h."""
    h = (3.0 * nu_m2_s * inflow_m2_s / (g_m_s2 * math.sin(math.radians(angle_deg)))) ** (1.0 / 3.0)
    return h, inflow_m2_s / h


def inlet_ports(inlet, l0_m, n_ports, inflow_m2_s, params, droplet_diameter_m):
    """(port_start, sites, group size, default velocity m/s, description) of an inlet family.

    column: n_ports single sites stacked at x = 0 (heights l0 .. n_ports l0), created
      moving at the reference droplet speed; rest: the same column, created at rest;
    film: one column of n_layers = round(h_Nusselt / l0) (>= 1) sites, created together
      at u = Q / (n_layers l0), so that consecutive columns land l0 apart and the film
      carries Q; droplet: one whole droplet of the given diameter (the droplet study's
      lattice circle, its left edge at x = 0) on the wall, created sliding at the
      reference droplet speed (created at rest, droplets clog the inlet from a few
      hundred mm^2/s on: each needs ~30 ms to clear its own diameter).
    Every site is at least the resting height h = l0 above the wall (eq. 13)."""
    if inlet in ("column", "rest"):
        sites = port_positions(l0_m, n_ports)
        port_start = np.arange(n_ports + 1, dtype=np.int64)
        u = U_REFERENCE_M_S if inlet == "column" else 0.0
        return port_start, sites, 1, u, f"column of {n_ports} single-particle ports"
    if inlet == "film":
        ph = params.physics
        h, _ = nusselt_film(inflow_m2_s, ph.nu_m2_s, ph.g_m_s2, ph.angle_deg)
        layers = max(1, int(round(h / l0_m)))
        sites = port_positions(l0_m, layers)
        u = inflow_m2_s / (layers * l0_m)
        return (np.array([0, layers], dtype=np.int64), sites, layers, u,
                f"film of {layers} layer(s) (Nusselt thickness {h * 1e3:.3g} mm)")
    if inlet == "droplet":
        sites = droplet_positions(l0_m, droplet_diameter_m)
        sites[:, 0] -= sites[:, 0].min()
        m = len(sites)
        return (np.array([0, m], dtype=np.int64), sites, m, U_REFERENCE_M_S,
                f"droplets of {droplet_diameter_m * 1e3:g} mm ({m} particles)")
    raise ParameterError(f"inlet = {inlet!r} is not one of {', '.join(INLETS)}")


def creation_schedule(l0_m, inflow_m2_s, t_end_s, dt_s, n_ports, seed, group_size=1,
                      random_intervals=False):
    """(due_step, port) of every creation in [0, t_end], drawn up front from the seed.

    A creation brings group_size particles, one every dt_in = group_size l0^2 / Q
    seconds (the mean rate Q / l0^2 particles per second). Regular intervals
    (creation k due at (k+1) dt_in) at a random port, or, with random_intervals,
    intervals drawn uniformly from [0.5, 1.5] dt_in (same mean: the rate stays Q)."""
    dt_in = group_size * l0_m * l0_m / inflow_m2_s
    count = int(math.floor(t_end_s / dt_in + 1e-9))
    rng = np.random.default_rng(seed)
    if random_intervals:
        due_t = np.cumsum(dt_in * rng.uniform(0.5, 1.5, size=count))
    else:
        due_t = dt_in * (1.0 + np.arange(count))
    due_step = np.floor(due_t / dt_s + 1e-9).astype(np.int64)
    ports = rng.integers(0, n_ports, size=count).astype(np.int64)
    keep = due_step < int(round(t_end_s / dt_s))
    return due_step[keep], ports[keep], dt_in


class FlowSimulation(Simulation):
    def __init__(self, params, l0_m, inflow_m2_s, seed, t_end_s, line_m, n_ports=4,
                 clearance_l0=1.0, inlet_velocity_m_s=None, margin_m=None,
                 eject_speed_m_s=3.0 * U_REFERENCE_M_S, eject_band_m=0.010, inlet=DEFAULT_INLET,
                 inlet_droplet_diameter_mm=INLET_DROPLET_DIAMETER_MM, initial_positions=None,
                 initial_velocities=None, k_table=None):
        """initial_positions / initial_velocities (N, 2), m and m/s: particles present at
        t = 0 besides the inlet's (ids 0..N-1, counted as created), for constructed
        cases and profiling. k_table: the size-aware k's table (mps.roughness), or None."""
        from ..wall import flat_wall
        re_m = params.numerics.re * l0_m
        margin = max(0.010, 5.0 * re_m) if margin_m is None else margin_m
        x_end = line_m + margin
        x_min = -20.0 * l0_m
        segments = flat_wall(x_min - re_m, x_end + re_m)
        self.port_start, self.sites, group, u_default, description = inlet_ports(
            inlet, l0_m, n_ports, inflow_m2_s, params, inlet_droplet_diameter_mm * 1e-3)
        u_in = u_default if inlet_velocity_m_s is None else float(inlet_velocity_m_s)
        n_groups = len(self.port_start) - 1    # the ports the schedule draws from
        n_over = overflow_ports(inlet, l0_m, n_groups, inflow_m2_s, u_in)
        if n_over:
            self.sites = port_positions(l0_m, n_groups + n_over)
            self.port_start = np.arange(n_groups + n_over + 1, dtype=np.int64)
        eject_top = float(self.sites[:self.port_start[n_groups], 1].max())
        self.sched_step, self.sched_port, self.dt_in_s = creation_schedule(
            l0_m, inflow_m2_s, t_end_s, params.numerics.dt_s, n_groups, seed, group_size=group,
            random_intervals=inlet in ("film", "droplet"))
        start = np.zeros((0, 2)) if initial_positions is None else np.asarray(initial_positions,
                                                                               dtype=np.float64)
        m = len(self.sched_step) * group + len(start)
        super().__init__(params, start, segments, velocities=initial_velocities, capacity=m + 1,
                         k_table=k_table)
        self.ports = self.sites
        self.fpar = np.zeros(F.N_FPAR)
        self.fpar[F.P_X_LINE] = line_m
        self.fpar[F.P_X_END] = x_end
        self.fpar[F.P_X_MIN] = x_min
        self.fpar[F.P_Y_MAX] = 0.2
        self.fpar[F.P_CLEAR] = clearance_l0 * l0_m
        self.fpar[F.P_EJECT_SPEED] = eject_speed_m_s
        self.fpar[F.P_EJECT_HEIGHT] = eject_top + eject_band_m
        self.fpar[F.P_U_IN_X] = u_in
        self.fpar[F.P_U_IN_Y] = 0.0
        self.fpar[F.P_N_DRAWN] = n_groups
        self.fstat = np.zeros(F.N_FSTAT, dtype=np.int64)
        self.fstat[F.F_CREATED] = len(start)
        cap = m + 1
        self.ids = np.zeros(cap, dtype=np.int64)
        self.ids[:len(start)] = np.arange(len(start))
        self.x_old = np.zeros(cap)
        self.crossed = np.zeros(cap, dtype=np.bool_)
        self.ejected = np.zeros(cap, dtype=np.bool_)
        self.ejected_x = np.full(cap, np.nan)
        self.fast = np.zeros(cap, dtype=np.bool_)
        self.cross = F.make_crossings(cap)
        self.cluster_top_scratch = np.zeros(cap)
        self.flow = F.FlowArrays(ids=self.ids, sched_step=self.sched_step, sched_port=self.sched_port,
                                 port_start=self.port_start, sites=self.sites, fpar=self.fpar,
                                 fstat=self.fstat, x_old=self.x_old, crossed=self.crossed,
                                 ejected=self.ejected, ejected_x=self.ejected_x, fast=self.fast,
                                 cross=self.cross,
                                 top=self.cluster_top_scratch)
        self.inflow_m2_s = float(inflow_m2_s)
        self.l0_m = float(l0_m)
        if inlet in ("column", "rest"):
            capacity = (n_groups + n_over) * l0_m * u_in * 1e6
        else:
            capacity = np.nan
        self._layout = {"inlet": inlet, "inlet_description": description, "n_ports": n_groups,
                        "overflow_ports": n_over,
                        "capacity_mm2_s": capacity,
                        "particles_per_creation": group, "clearance_l0": clearance_l0,
                        "inlet_velocity_m_s": u_in, "x_end_m": x_end,
                        "x_min_m": x_min, "margin_m": margin, "eject_speed_m_s": eject_speed_m_s,
                        "eject_height_m": float(self.fpar[F.P_EJECT_HEIGHT]),
                        "dt_in_s": self.dt_in_s, "scheduled": m,
                        "random_intervals": int(inlet in ("film", "droplet"))}
        if inlet == "droplet":
            self._layout["droplet_diameter_mm"] = float(inlet_droplet_diameter_mm)

    @property
    def layout(self):
        """The inlet's layout and, as of now, its state (`inlet_state`): "ok", or what went
        wrong: "clogged" (what was due is not all created), "ejects" (particles were ejected),
        both joined by ", "; with the overflow creations and the delivered fraction."""
        out = dict(self._layout)
        out.update(self.inlet_state())
        return out

    def inlet_state(self):
        fs = self.fstat
        group = int(self._layout["particles_per_creation"])
        due = int(fs[F.F_PTR]) * group + (int(fs[F.F_CREATED]) - int(fs[F.F_GROUPS]) * group)
        created = int(fs[F.F_CREATED])
        waiting = int(fs[F.F_QUEUE]) * group
        problems = []
        if waiting > max(group, CLOG_TOLERANCE * due):
            problems.append("clogged")
        if int(fs[F.F_EJECTED]) > 0:
            problems.append("ejects")
        x_mm = 1e3 * self.ejected_x[self.ejected]
        return {"state": ", ".join(problems) if problems else "ok",
                "delivered_fraction": created / due if due else 1.0,
                "overflow_creations": int(fs[F.F_OVERFLOW]),
                "ejected": int(fs[F.F_EJECTED]),
                # where the ejected particles left the water, down the slope from the ports
                # (NaN: none): the inlet's own (x near 0) or downstream splashes
                "ejection_x_min_mm": float(x_mm.min()) if x_mm.size else float("nan"),
                "ejection_x_median_mm": float(np.median(x_mm)) if x_mm.size else float("nan")}

    def advance(self, n_steps):
        self.call_step_loop(
            F.advance_flow, F.advance_flow_par,
            (self.cfg, self.segments, self.z_tab, self.fwet_tab, self.pos, self.vel, self.press,
             self.n_arr, self.work),
            (int(n_steps), self.flow))
        self.time_s = self.counters[C_STEPS] * self.cfg.dt
        return self.counters[C_STATUS] == STATUS_OK

    def sample(self):
        n = self.n
        out = np.zeros(4)
        out[0] = n
        out[1] = self.fstat[F.F_CREATED]
        out[2] = self.fstat[F.F_CROSSINGS]
        out[3] = float(np.mean(self.vel[:n, 0])) if n else 0.0
        return out

    def crossings(self):
        """The first crossings so far, as a Crossings of arrays (copies)."""
        c = int(self.fstat[F.F_CROSSINGS])
        return F.Crossings(*(a[:c].copy() for a in self.cross))
