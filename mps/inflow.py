"""Compiled pieces of the water-flow scene: inflow ports, measurement line, removal.

They wrap `timestep.step` in `advance_flow`, so a droplet run never does any
of this work. Particle ids are permanent (creation order); array slots are
not: a removed particle's slot is refilled by the last particle.

fstat[] slots (int64): see F_* below. fpar[] (float64): see P_* below.
"""

import numpy as np
from numba import njit

from .timestep import C_STEPS, counted_step, counted_step_par

F_PTR, F_QUEUE, F_CREATED, F_REMOVED_END, F_REMOVED_OUT, F_CROSSINGS, F_DEFERRED, \
    F_MAX_QUEUE, F_EJECTED = range(9)
N_FSTAT = 9
P_X_LINE, P_X_END, P_X_MIN, P_Y_MAX, P_CLEAR, P_EJECT_SPEED, P_EJECT_HEIGHT, \
    P_U_IN_X, P_U_IN_Y = range(9)
N_FPAR = 9


@njit(cache=True)
def _port_is_clear(pos, n, px, py, clear2):
    for i in range(n):
        dx = pos[i, 0] - px
        dy = pos[i, 1] - py
        if dx * dx + dy * dy < clear2:
            return False
    return True


@njit(cache=True)
def create_particles(pos, vel, press, press_raw, ids, n_arr, step_no, sched_step, sched_port,
                     ports, fpar, fstat, ref_pos):
    """Queue the creations due by step_no and create as many as ports allow.

    A creation goes to its scheduled port, or, when a particle is closer than
    the clearance to that port, to the next clear port in cyclic order; if all
    are blocked it waits (deferred) and is retried next step. Returns the
    number created.
    """
    while fstat[F_PTR] < sched_step.shape[0] and sched_step[fstat[F_PTR]] <= step_no:
        fstat[F_PTR] += 1
        fstat[F_QUEUE] += 1
    if fstat[F_QUEUE] > fstat[F_MAX_QUEUE]:
        fstat[F_MAX_QUEUE] = fstat[F_QUEUE]
    clear2 = fpar[P_CLEAR] * fpar[P_CLEAR]
    n_ports = ports.shape[0]
    made = 0
    # the creation at the head of the queue is the oldest due one
    while fstat[F_QUEUE] > 0:
        k = fstat[F_PTR] - fstat[F_QUEUE]      # schedule index of the oldest waiting
        first = sched_port[k]
        n = n_arr[0]
        chosen = -1
        for t in range(n_ports):
            p = (first + t) % n_ports
            if _port_is_clear(pos, n, ports[p, 0], ports[p, 1], clear2):
                chosen = p
                break
        if chosen < 0:
            fstat[F_DEFERRED] += 1
            break
        if n >= pos.shape[0]:
            break  # capacity (sized for the whole schedule) cannot be exceeded
        pos[n, 0] = ports[chosen, 0]
        pos[n, 1] = ports[chosen, 1]
        vel[n, 0] = fpar[P_U_IN_X]
        vel[n, 1] = fpar[P_U_IN_Y]
        press[n] = 0.0
        press_raw[n] = 0.0
        ids[n] = fstat[F_CREATED]
        fstat[F_CREATED] += 1
        fstat[F_QUEUE] -= 1
        n_arr[0] = n + 1
        made += 1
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
def mark_ejections(pos, vel, n, ids, fpar, ejected, fstat):
    """Flag (once per id) particles faster than the ejection speed or above the band."""
    v2lim = fpar[P_EJECT_SPEED] * fpar[P_EJECT_SPEED]
    for i in range(n):
        v2 = vel[i, 0] * vel[i, 0] + vel[i, 1] * vel[i, 1]
        if (v2 > v2lim or pos[i, 1] > fpar[P_EJECT_HEIGHT]) and not ejected[ids[i]]:
            ejected[ids[i]] = True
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
def advance_flow(cfg, segments, z_tab, fwet_tab, pos, vel, press, n_arr, ws, nbr, wpair,
                 pair_idx, a_val, n_steps, ids, sched_step, sched_port, ports, fpar, fstat,
                 x_old, crossed, ejected, cross_t, cross_id, cross_vx, cross_vy, cross_h):
    """n_steps flow steps: create, step, record crossings and ejections, remove."""
    dt = cfg.dt
    for _ in range(n_steps):
        step_no = ws.counters[C_STEPS]
        create_particles(pos, vel, press, ws.press_raw, ids, n_arr, step_no, sched_step,
                         sched_port, ports, fpar, fstat, ws.ref_pos)
        n = n_arr[0]
        for i in range(n):
            x_old[i] = pos[i, 0]
        ok, nbr, wpair, pair_idx, a_val = counted_step(cfg, segments, z_tab, fwet_tab, pos, vel,
                                                    press, n, ws, nbr, wpair, pair_idx, a_val)
        if not ok:
            break
        record_crossings(pos, vel, n, ids, x_old, step_no * dt, dt, fpar, crossed, cross_t,
                         cross_id, cross_vx, cross_vy, cross_h, fstat)
        mark_ejections(pos, vel, n, ids, fpar, ejected, fstat)
        remove_outside(pos, vel, press, ws.press_raw, ids, n_arr, fpar, fstat, ws.ref_pos)
    return nbr, wpair, pair_idx, a_val


@njit(cache=True)
def advance_flow_par(cfg, segments, z_tab, fwet_tab, pos, vel, press, n_arr, ws, pw, split_min,
                     n_tasks, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint, n_steps, ids,
                     sched_step, sched_port, ports, fpar, fstat, x_old, crossed, ejected, cross_t,
                     cross_id, cross_vx, cross_vy, cross_h):
    """advance_flow with the threaded step (timestep.step_par): the same loop."""
    dt = cfg.dt
    for _ in range(n_steps):
        step_no = ws.counters[C_STEPS]
        create_particles(pos, vel, press, ws.press_raw, ids, n_arr, step_no, sched_step,
                         sched_port, ports, fpar, fstat, ws.ref_pos)
        n = n_arr[0]
        for i in range(n):
            x_old[i] = pos[i, 0]
        ok, nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint = counted_step_par(
            cfg, segments, z_tab, fwet_tab, pos, vel, press, n, ws, pw, split_min, n_tasks, nbr,
            wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint)
        if not ok:
            break
        record_crossings(pos, vel, n, ids, x_old, step_no * dt, dt, fpar, crossed, cross_t,
                         cross_id, cross_vx, cross_vy, cross_h, fstat)
        mark_ejections(pos, vel, n, ids, fpar, ejected, fstat)
        remove_outside(pos, vel, press, ws.press_raw, ids, n_arr, fpar, fstat, ws.ref_pos)
    return nbr, wpair, pair_idx, a_val, pval, pvt, pinv, flags, pint
