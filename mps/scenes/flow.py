"""Water-flow scene (paper 4, Table 3): particles created at inflow ports at the
top of the slope, a measurement line down the slope.

Inlet design (SPEC 2; each choice answers one failure seen at inlets):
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

from .. import inflow as F
from ..params import ParameterError
from ..simulation import Simulation
from ..timestep import C_STATUS, C_STEPS, STATUS_OK

U_REFERENCE_M_S = 0.47


def port_positions(l0_m, n_ports):
    return np.column_stack([np.zeros(n_ports), l0_m * (1.0 + np.arange(n_ports))])


def creation_schedule(l0_m, inflow_m2_s, t_end_s, dt_s, n_ports, seed):
    """(due_step, port) of every creation in [0, t_end], drawn up front from the seed."""
    dt_in = l0_m * l0_m / inflow_m2_s
    count = int(math.floor(t_end_s / dt_in + 1e-9))
    due_t = dt_in * (1.0 + np.arange(count))
    due_step = np.floor(due_t / dt_s + 1e-9).astype(np.int64)
    rng = np.random.default_rng(seed)
    ports = rng.integers(0, n_ports, size=count).astype(np.int64)
    keep = due_step < int(round(t_end_s / dt_s))
    return due_step[keep], ports[keep], dt_in


class FlowSimulation(Simulation):
    def __init__(self, params, l0_m, inflow_m2_s, seed, t_end_s, line_m, n_ports=4,
                 clearance_l0=1.0, inlet_velocity_m_s=U_REFERENCE_M_S, margin_m=None,
                 eject_speed_m_s=3.0 * U_REFERENCE_M_S, eject_band_m=0.010):
        from ..wall import flat_wall
        re_m = params.numerics.re * l0_m
        margin = max(0.010, 5.0 * re_m) if margin_m is None else margin_m
        x_end = line_m + margin
        x_min = -20.0 * l0_m
        segments = flat_wall(x_min - re_m, x_end + re_m)
        self.sched_step, self.sched_port, self.dt_in_s = creation_schedule(
            l0_m, inflow_m2_s, t_end_s, params.numerics.dt_s, n_ports, seed)
        m = len(self.sched_step)
        super().__init__(params, np.zeros((0, 2)), segments, capacity=m + 1)
        self.ports = port_positions(l0_m, n_ports)
        self.fpar = np.zeros(F.N_FPAR)
        self.fpar[F.P_X_LINE] = line_m
        self.fpar[F.P_X_END] = x_end
        self.fpar[F.P_X_MIN] = x_min
        self.fpar[F.P_Y_MAX] = 0.2
        self.fpar[F.P_CLEAR] = clearance_l0 * l0_m
        self.fpar[F.P_EJECT_SPEED] = eject_speed_m_s
        self.fpar[F.P_EJECT_HEIGHT] = self.ports[-1, 1] + eject_band_m
        self.fpar[F.P_U_IN_X] = inlet_velocity_m_s
        self.fpar[F.P_U_IN_Y] = 0.0
        self.fstat = np.zeros(F.N_FSTAT, dtype=np.int64)
        cap = m + 1
        self.ids = np.zeros(cap, dtype=np.int64)
        self.x_old = np.zeros(cap)
        self.crossed = np.zeros(cap, dtype=np.bool_)
        self.ejected = np.zeros(cap, dtype=np.bool_)
        self.cross = {k: np.zeros(cap) for k in ("t", "vx", "vy", "h")}
        self.cross_id = np.zeros(cap, dtype=np.int64)
        self.layout = {"n_ports": n_ports, "clearance_l0": clearance_l0,
                       "inlet_velocity_m_s": inlet_velocity_m_s, "x_end_m": x_end,
                       "x_min_m": x_min, "margin_m": margin, "eject_speed_m_s": eject_speed_m_s,
                       "eject_height_m": float(self.fpar[F.P_EJECT_HEIGHT]),
                       "dt_in_s": self.dt_in_s, "scheduled": m}

    def advance(self, n_steps):
        self.call_step_loop(
            F.advance_flow, F.advance_flow_par,
            (self.cfg, self.segments, self.z_tab, self.fwet_tab, self.pos, self.vel, self.press,
             self.n_arr, self.work),
            (int(n_steps), self.ids, self.sched_step, self.sched_port, self.ports, self.fpar,
             self.fstat, self.x_old, self.crossed, self.ejected, self.cross["t"], self.cross_id,
             self.cross["vx"], self.cross["vy"], self.cross["h"]))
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
        c = int(self.fstat[F.F_CROSSINGS])
        return (self.cross["t"][:c].copy(), self.cross_id[:c].copy(), self.cross["vx"][:c].copy(),
                self.cross["vy"][:c].copy(), self.cross["h"][:c].copy())


def validate_flow(l0_mm, inflow_mm2_s, line_mm, n_ports, clearance_l0, t_end_s):
    for name, v, lo, hi, unit in (("inflow", inflow_mm2_s, 0.0, 1.0e4, " mm2/s"),
                                  ("line", line_mm, 0.0, 1.0e4, " mm"),
                                  ("t_end", t_end_s, 0.0, 100.0, " s")):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo < v <= hi):
            raise ParameterError(f"{name} = {v!r}{unit} is outside its valid range ({lo:g}, {hi:g}]{unit}")
    if not (isinstance(n_ports, int) and 1 <= n_ports <= 64):
        raise ParameterError(f"n_ports = {n_ports!r} is outside its valid range [1, 64]")
    if not (0.5 <= clearance_l0 <= 3.0):
        raise ParameterError(f"clearance = {clearance_l0!r} l0 is outside its valid range [0.5, 3] l0")
    if line_mm <= 3.1 * l0_mm * n_ports:
        raise ParameterError(f"line = {line_mm!r} mm is outside its valid range: it must lie past the "
                             f"inlet ports ({3.1 * l0_mm * n_ports:.3g} mm)")
