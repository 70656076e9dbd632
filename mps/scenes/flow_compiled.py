"""The water-flow scene's compiled parts: inflow ports, measurement line, removal.

They sit beside the scene (mps/scenes/flow.py builds the ports, schedule and
line; this holds what runs each step) and wrap `timestep.counted_step` in
`advance_flow`, so the time step knows nothing of them and a droplet run never
does any of this work (the droplet's own compiled part is
mps/scenes/droplet_observables.py). Particle ids are permanent (creation
order); array slots are not: a removed particle's slot is refilled by the last
particle.

fstat[] slots (int64): see F_* below. fpar[] (float64): see P_* below.
"""

from collections import namedtuple

import numpy as np
from numba import njit

from ..clusters import label_clusters
from ..timestep import C_STEPS, _ensure_list, counted_step, counted_step_par

# What crosses the line, one entry per first crossing (capacity = particles a
# run can create): time, particle id, velocity, height, and the size and top
# height of the cluster (particles within re, paper eq. 4's reach) it belongs to.
Crossings = namedtuple("Crossings", ["t", "pid", "vx", "vy", "h", "cluster_size", "cluster_top"])


# The flow scene's arrays of one run, bundled for the compiled loop (c: the capacity, every
# particle the schedule can create, + 1); one line each. The scene's attributes of the same
# names are these arrays.
FlowArrays = namedtuple(
    "FlowArrays",
    [
        "ids",         # (c) the permanent id (creation order) of the particle in each slot
        "sched_step",  # (creations) the step at which each scheduled creation is due
        "sched_port",  # (creations) its port (group of sites)
        "port_start",  # (ports + 1) port p's sites are sites[port_start[p]:port_start[p + 1]]
        "sites",       # (sites, 2) where particles are created, m
        "fpar",        # (N_FPAR) float parameters, slots P_*
        "fstat",       # (N_FSTAT) int64 counters and the schedule's cursor, slots F_*
        "x_old",       # (c) each slot's x before the step, for the crossing test
        "crossed",     # (c) by id: has crossed the line (a particle counts once)
        "ejected",     # (c) by id: was ejected (mark_ejections)
        "ejected_x",   # (c) by id: its x (down the slope from the ports) when flagged, m; NaN: never
        "fast",        # (c) by id: was faster than the ejection speed
        "cross",       # the Crossings so far, F_CROSSINGS of them
        "top",         # (c) scratch: each cluster's top height, by root
    ],
)


def make_crossings(capacity):
    c = int(capacity)
    f = np.zeros
    return Crossings(t=f(c), pid=f(c, np.int64), vx=f(c), vy=f(c), h=f(c),
                     cluster_size=f(c, np.int64), cluster_top=f(c))

F_PTR, F_QUEUE, F_CREATED, F_REMOVED_END, F_REMOVED_OUT, F_CROSSINGS, F_DEFERRED, \
    F_MAX_QUEUE, F_EJECTED, F_GROUPS, F_FAST, F_OVERFLOW = range(12)
N_FSTAT = 12
# P_N_DRAWN: the ports the schedule draws from (0 .. P_N_DRAWN - 1); ports from P_N_DRAWN
# on are overflow ports, used (lowest first) only when every drawn port is blocked.
# 0 means every port is drawn (no overflow ports).
P_X_LINE, P_X_END, P_X_MIN, P_Y_MAX, P_CLEAR, P_EJECT_SPEED, P_EJECT_HEIGHT, \
    P_U_IN_X, P_U_IN_Y, P_N_DRAWN = range(10)
N_FPAR = 10


@njit(cache=True)
def _port_is_clear(pos, n, sites, s0, s1, clear2):
    """No particle closer than the clearance to any of the port's sites s0..s1-1.

    A box around the sites (grown by the clearance) screens the particles, so a
    whole-droplet port costs O(n) plus the few particles near it."""
    c = clear2 ** 0.5
    xlo = sites[s0, 0]
    xhi = xlo
    ylo = sites[s0, 1]
    yhi = ylo
    for s in range(s0 + 1, s1):
        xlo = min(xlo, sites[s, 0])
        xhi = max(xhi, sites[s, 0])
        ylo = min(ylo, sites[s, 1])
        yhi = max(yhi, sites[s, 1])
    xlo -= c
    xhi += c
    ylo -= c
    yhi += c
    for i in range(n):
        px = pos[i, 0]
        py = pos[i, 1]
        if px < xlo or px > xhi or py < ylo or py > yhi:
            continue
        for s in range(s0, s1):
            dx = px - sites[s, 0]
            dy = py - sites[s, 1]
            if dx * dx + dy * dy < clear2:
                return False
    return True


@njit(cache=True)
def create_particles(pos, vel, press, press_raw, ids, n_arr, step_no, sched_step, sched_port,
                     port_start, sites, fpar, fstat, ref_pos):
    """Queue the creations due by step_no and create as many as ports allow.

    A port is a group of sites (port_start[p] .. port_start[p+1]-1 in sites):
    one site for the column inlet, a whole film column or droplet for the others;
    a creation fills every site of its port at once. It goes to its scheduled
    port, or, when a particle is closer than the clearance to one of that port's
    sites, to the next clear port in cyclic order (among the drawn ports); if all are
    blocked, to the lowest clear overflow port (ports P_N_DRAWN.., counted in
    F_OVERFLOW); if those are blocked too it waits (deferred) and is retried next step.
    Returns the number of particles created. Without overflow ports, or while a drawn
    port is clear, this is exactly the column of drawn ports alone.
    """
    while fstat[F_PTR] < sched_step.shape[0] and sched_step[fstat[F_PTR]] <= step_no:
        fstat[F_PTR] += 1
        fstat[F_QUEUE] += 1
    if fstat[F_QUEUE] > fstat[F_MAX_QUEUE]:
        fstat[F_MAX_QUEUE] = fstat[F_QUEUE]
    clear2 = fpar[P_CLEAR] * fpar[P_CLEAR]
    n_all = port_start.shape[0] - 1
    n_ports = int(fpar[P_N_DRAWN])
    if n_ports <= 0 or n_ports > n_all:
        n_ports = n_all
    made = 0
    # the creation at the head of the queue is the oldest due one
    while fstat[F_QUEUE] > 0:
        k = fstat[F_PTR] - fstat[F_QUEUE]      # schedule index of the oldest waiting
        first = sched_port[k]
        n = n_arr[0]
        chosen = -1
        for t in range(n_ports):
            p = (first + t) % n_ports
            if _port_is_clear(pos, n, sites, port_start[p], port_start[p + 1], clear2):
                chosen = p
                break
        if chosen < 0:
            for p in range(n_ports, n_all):
                if _port_is_clear(pos, n, sites, port_start[p], port_start[p + 1], clear2):
                    chosen = p
                    fstat[F_OVERFLOW] += 1
                    break
        if chosen < 0:
            fstat[F_DEFERRED] += 1
            break
        s0 = port_start[chosen]
        s1 = port_start[chosen + 1]
        if n + (s1 - s0) > pos.shape[0]:
            break  # capacity (sized for the whole schedule) cannot be exceeded
        for s in range(s0, s1):
            pos[n, 0] = sites[s, 0]
            pos[n, 1] = sites[s, 1]
            vel[n, 0] = fpar[P_U_IN_X]
            vel[n, 1] = fpar[P_U_IN_Y]
            press[n] = 0.0
            press_raw[n] = 0.0
            ids[n] = fstat[F_CREATED]
            fstat[F_CREATED] += 1
            n += 1
            made += 1
        fstat[F_GROUPS] += 1
        fstat[F_QUEUE] -= 1
        n_arr[0] = n
    if made > 0:
        for i in range(n_arr[0]):
            ref_pos[i, 0] = np.inf  # new particles: the neighbour list must be rebuilt
    return made


@njit(cache=True)
def record_crossings(pos, vel, n, ids, x_old, t_old, dt, fpar, crossed, cross_t, cross_id,
                     cross_vx, cross_vy, cross_h, fstat):
    """Record each particle's first crossing of x = x_line during the last step.

    Exact for any motion within one step: the step moved a particle from
    x_old to x, and it crossed iff x_old < x_line <= x. The crossing time is
    interpolated linearly within the step; velocity and height are those at
    the end of the step. A particle is counted once, at its first crossing.
    """
    xl = fpar[P_X_LINE]
    for i in range(n):
        if x_old[i] < xl <= pos[i, 0]:
            pid = ids[i]
            if crossed[pid]:
                continue
            crossed[pid] = True
            c = fstat[F_CROSSINGS]
            frac = (xl - x_old[i]) / (pos[i, 0] - x_old[i])
            cross_t[c] = t_old + frac * dt
            cross_id[c] = pid
            cross_vx[c] = vel[i, 0]
            cross_vy[c] = vel[i, 1]
            cross_h[c] = pos[i, 1]
            fstat[F_CROSSINGS] = c + 1


@njit(cache=True)
def mark_ejections(cfg, pos, vel, n, ids, fpar, ws, ejected, ejected_x, fast, fstat):
    """Flag (once per id) fast particles and ejected ones.

    fast: ever faster than the ejection speed (3 x 0.47 m/s), wherever it is; a
    particle splashing into a slow droplet is fast for a few steps inside the water.
    ejected: thrown out of the water, the paper's "ejected at high speed"
    (Kushiya et al., section 4): faster than the ejection speed while detached
    (no fluid neighbour within re and farther than re from the wall, from the
    step's number density at r*), or ever higher than the band (the inlet's top port +
    eject_band, P_EJECT_HEIGHT) anywhere on the slope. ejected_x: where (x) each was flagged,
    so that a run can say whether its ejections come from the inlet or from downstream."""
    v2lim = fpar[P_EJECT_SPEED] * fpar[P_EJECT_SPEED]
    reach = cfg.re * cfg.l0
    for i in range(n):
        v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        is_fast = v2 > v2lim
        if is_fast and not fast[ids[i]]:
            fast[ids[i]] = True
            fstat[F_FAST] += 1
        if ejected[ids[i]]:
            continue
        detached = ws.nd_fluid[i] <= 0.0 and not (ws.wall_on[i] and ws.wall_d[i] < reach)
        if (is_fast and detached) or pos[i, 1] > fpar[P_EJECT_HEIGHT]:
            ejected[ids[i]] = True
            ejected_x[ids[i]] = pos[i, 0]
            fstat[F_EJECTED] += 1


@njit(cache=True)
def remove_outside(pos, vel, press, press_raw, ids, n_arr, fpar, fstat, ref_pos):
    """Remove particles past the end of the slope or out of the domain box; counted."""
    n = n_arr[0]
    i = 0
    removed = 0
    while i < n:
        x = pos[i, 0]
        y = pos[i, 1]
        past_end = x > fpar[P_X_END]
        out = x < fpar[P_X_MIN] or y > fpar[P_Y_MAX] or y < -fpar[P_CLEAR]
        if past_end or out:
            if past_end:
                fstat[F_REMOVED_END] += 1
            else:
                fstat[F_REMOVED_OUT] += 1
            last = n - 1
            pos[i, 0] = pos[last, 0]
            pos[i, 1] = pos[last, 1]
            vel[i, 0] = vel[last, 0]
            vel[i, 1] = vel[last, 1]
            press[i] = press[last]
            press_raw[i] = press_raw[last]
            ids[i] = ids[last]
            n -= 1
            removed += 1
        else:
            i += 1
    n_arr[0] = n
    if removed > 0:
        for k in range(n):
            ref_pos[k, 0] = np.inf
    return removed


@njit(cache=True)
def label_crossing_clusters(cfg, pos, n, ids, x_old, fpar, ws, nbr, cr, c0, c1, top):
    """Cluster size and top height of each crossing c0..c1-1 of this step.

    Clusters as the droplet's (mps.clusters): particles closer than re are
    connected. Uses the step's neighbour list, rebuilt here only if it is stale,
    which the next step would do at the same positions (so results do not change).
    `top` is scratch of capacity length."""
    main = label_clusters(pos, n, ws.order, ws.start, nbr, cfg.re * cfg.l0, ws.parent, ws.size)
    if main < 0:
        return
    for i in range(n):
        top[i] = -np.inf
    for i in range(n):
        r = ws.parent[i]
        if pos[i, 1] > top[r]:
            top[r] = pos[i, 1]
    xl = fpar[P_X_LINE]
    for i in range(n):
        if x_old[i] < xl <= pos[i, 0]:
            for c in range(c0, c1):
                if cr.pid[c] == ids[i]:
                    r = ws.parent[i]
                    cr.cluster_size[c] = ws.size[r]
                    cr.cluster_top[c] = top[r]
                    break


@njit(cache=True)
def before_step(pos, vel, press, n_arr, ws, fl):
    """Create the particles due, keep every x for the crossing test; returns n."""
    create_particles(pos, vel, press, ws.press_raw, fl.ids, n_arr, ws.counters[C_STEPS],
                     fl.sched_step, fl.sched_port, fl.port_start, fl.sites, fl.fpar, fl.fstat,
                     ws.ref_pos)
    n = n_arr[0]
    x_old = fl.x_old
    for i in range(n):
        x_old[i] = pos[i, 0]
    return n


@njit(cache=True)
def after_step(cfg, pos, vel, press, n, n_arr, ws, lists, fl):
    """Record the step's crossings (and what crosses), ejections, removals; returns the lists
    (timestep.Lists; rebuilt here only when stale, as the next step would at the same positions)."""
    dt = cfg.dt
    step_no = ws.counters[C_STEPS] - 1   # the step just counted
    fstat = fl.fstat
    cr = fl.cross
    c0 = fstat[F_CROSSINGS]
    record_crossings(pos, vel, n, fl.ids, fl.x_old, step_no * dt, dt, fl.fpar, fl.crossed, cr.t,
                     cr.pid, cr.vx, cr.vy, cr.h, fstat)
    if fstat[F_CROSSINGS] > c0:
        lists = _ensure_list(cfg, pos, n, ws, lists)
        label_crossing_clusters(cfg, pos, n, fl.ids, fl.x_old, fl.fpar, ws, lists.nbr, cr, c0,
                                fstat[F_CROSSINGS], fl.top)
    mark_ejections(cfg, pos, vel, n, fl.ids, fl.fpar, ws, fl.ejected, fl.ejected_x, fl.fast, fstat)
    remove_outside(pos, vel, press, ws.press_raw, fl.ids, n_arr, fl.fpar, fstat, ws.ref_pos)
    return lists


@njit(cache=True)
def advance_flow(cfg, segments, z_tab, fwet_tab, pos, vel, press, n_arr, ws, lists, n_steps, fl):
    """n_steps flow steps: create, step, record crossings (and what crosses), ejections, remove.
    fl: the run's FlowArrays. Returns the lists (timestep.Lists)."""
    for _ in range(n_steps):
        n = before_step(pos, vel, press, n_arr, ws, fl)
        ok, lists = counted_step(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, lists)
        if not ok:
            break
        lists = after_step(cfg, pos, vel, press, n, n_arr, ws, lists, fl)
    return lists


@njit(cache=True)
def advance_flow_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n_arr, ws, pw, split_min,
                     threads, lists, pairs, n_steps, fl):
    """advance_flow with the threaded step (timestep.step_par): the same loop. A list
    rebuilt for the crossings' clusters is transposed by the next step (list version).
    Returns (lists, pairs)."""
    for _ in range(n_steps):
        n = before_step(pos, vel, press, n_arr, ws, fl)
        ok, lists, pairs = counted_step_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws,
                                            pw, split_min, threads, lists, pairs)
        if not ok:
            break
        lists = after_step(cfg, pos, vel, press, n, n_arr, ws, lists, fl)
    return lists, pairs
