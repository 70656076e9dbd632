"""The threaded step's pressure: number density, Poisson solve and gradient (eq. 5, 6, 13).

The same operators as mps/pressure.py, in sweeps that threads can share
(timestep.step_par uses them when a run asks for threads and is large
enough). The pair sweeps run in strips of particles (forces.pair_forces_par),
each the serial sweep, so number density, free surface, matrix and gradient
are bit for bit those of the serial step.

The conjugate gradient's SSOR sweeps run down and up the rows in order,
which no two threads can share within one connected body. Different
bodies are independent blocks of the matrix, so each body's sweeps run on
one thread, in the serial order: same numbers. The system is renumbered
part by part (build_pieces) so that every sweep runs over a range of
consecutive rows. A body of split_min rows or more is cut (list order:
strips across the slope) into A and B; the rows of B coupled to A form a
separator S, numbered after both. A and B minus S do not touch, so two
threads sweep them at once, and S follows them going down and precedes
them going up: this is SSOR on the renumbered matrix (a nested-dissection
order with one separator), and its iterations stay within a few per cent
of the serial order's (45.1 against 44.4 on the 10^4 droplet; block Jacobi
between two strips, an earlier form, took 55.4). The cut gives A as many
rows as B minus S, not half the body: S is swept by one thread alone.
The iteration, its stopping test (the same relative tolerance on the
preconditioned residual) and the matrix are unchanged; only the row order
of such a body's preconditioner differs, so its pressure agrees with the
serial solve to the CG tolerance, not to the bit. The parts depend on the
body alone, never on the number of threads: the result is the same on 1,
2 or more threads.
"""

import numpy as np
from numba import njit, prange

from .blocks import block_capacity, block_end
from .bodies import body_block, body_rows, label_bodies
from .buckets import counting_sort
from .clusters import _find, _join, _link
from .kernels import cutoff_distance, within_or_inf
from .neighbours import strip_bounds
from .pressure import (
    ONE,
    TWO,
    _count_solve,
    _gather_r2,
    _weights,
    add_wall_push,
    count_unanchored,
    finish_system,
    number_rows,
    pcg,
    ppe_coefficients,
)
from .wall import table_lookup

SPLIT_MIN_ROWS = 3000  # a body of fewer rows is solved whole (serial numbers); see README


@njit(parallel=True, cache=True)
def number_density_par(cfg, pos, n, order, start, nbr, wall_d, wall_on, z_tab, nd, nd_fluid, wpair,
                       cstart, cend, cnbr, acc, rank, bstart, bsrc, n_strips):
    """pressure.number_density on threads, the same numbers and compact list.

    A strip of ranks a thread (forces.pair_forces_par says how): the serial
    sweep within the strip, each particle started with the weights from
    earlier strips' rows (recomputed from its boundary pairs by the row's
    expressions, the same bits), a weight for a later strip's particle left
    to that strip. Each strip writes its compact rows from its own list
    position on (a row's compact entries never outrun its list entries) and
    leaves them there: row s is cstart[s]:cend[s], with a gap after each
    strip's last row (moving the strips down to close the gaps cost a serial
    copy of about half the list, 0.13-0.18 ms a step at 10^4 particles). The
    sums are made in acc by rank (each strip its own block of memory)."""
    l0 = cfg.l0
    re = cfg.re * l0
    re2 = re * re
    three = cfg.dim == 3
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for t in range(lo, hi):
            j = order[t]
            g = 0.0
            for b in range(np.uint64(bstart[t]), np.uint64(bstart[t + 1])):
                i = np.uint64(bsrc[b])
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                r2 = dx * dx + dy * dy
                if three:
                    dz = pos[j, 2] - pos[i, 2]
                    r2 += dz * dz
                r = cutoff_distance(r2, re2)  # r = re outside (0, re), branch-free
                g += re * (1.0 / r) - 1.0
            acc[t] = g
        m = np.uint64(start[lo])  # unsigned, as the serial sweep
        cap = block_capacity(lo, hi, start)  # the serial sweep's blocks, within the strip
        blk = np.empty((3, cap))
        s0 = lo
        while s0 < hi:
            s1 = block_end(start, s0, hi, cap)
            a0 = np.uint64(start[s0])
            _gather_r2(pos, order, start, nbr, s0, s1, three, blk)
            _weights(np.uint64(start[s1]) - a0, re, blk)
            for s in range(s0, s1):
                w_sum = 0.0
                cstart[s] = m
                for a in range(np.uint64(start[s]), np.uint64(start[s + 1])):
                    j = np.uint64(nbr[a])
                    k = a - a0
                    r2 = blk[0, k]
                    inside = (r2 < re2) & (r2 > 0.0)
                    w = blk[1, k]
                    w_sum += w
                    tj = rank[j]
                    if tj < hi:
                        acc[tj] += w
                    # branch-free append, as the serial sweep (m <= a: within the strip's entries)
                    cnbr[m] = j
                    wpair[m, 0] = w
                    wpair[m, 1] = blk[2, k]
                    m += np.uint64(inside)
                cend[s] = m
                acc[s] += w_sum
            s0 = s1
    cstart[n] = cend[n - 1] if n > 0 else 0  # the last row's end (with the gaps, not a count)
    for j in prange(n):  # by particle: each thread writes its own block of nd
        v = acc[rank[j]]
        nd_fluid[j] = v
        if wall_on[j]:
            d = wall_d[j] / l0
            if d < cfg.re:
                v += table_lookup(z_tab, cfg.table_r0, cfg.table_dr, d)
        nd[j] = v


@njit(parallel=True, cache=True)
def poisson_system_par(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, parent, anchored,
                       system, counters, rank, cross_i, cross_j, s_col, s_val, n_strips):
    """pressure.poisson_system on threads: the same rows, matrix, bodies and anchors.

    The ranks are cut into strips (strip_bounds), one a thread. Rows are numbered
    strip by strip (a count, then each strip from its offset: the serial
    numbering). Each strip assembles its rows as classify_assemble does, writing
    its entries from its own compact-list position (a row has no more entries than
    compact pairs), and joins its pairs by union-find; a pair whose later particle
    lies in a later strip, and a surface row's anchoring of such a particle, are
    left in (cross_i, cross_j) at the strip's compact position (cross_i -1: an
    anchor), so that no thread writes another strip's particles. The first strip
    writes its entries in place, each later one into (s_col, s_val) at the same
    positions; then every thread copies its share of them after the strips before
    (moving them down in place on one thread cost 0.21 ms a step at 10^4 particles),
    and this thread joins the left pairs. Every root is its body's smallest particle
    whatever the order of the unions (clusters._link), so the bodies are the serial
    ones, root for root; the anchor flags too. cross_i, cross_j, s_col, s_val:
    scratch as long as the list."""
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    a_diag, rhs, particle_of = system.a_diag, system.rhs, system.particle_of
    thresh, diag_c, src = ppe_coefficients(cfg)
    strip_rows = np.zeros(n_strips + 1, np.int64)  # rows before each strip
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        c = 0
        for s in range(lo, hi):
            c += nd[order[s]] >= thresh
        strip_rows[strip + 1] = c
    strip_rows[0] = 0
    for strip in range(n_strips):
        strip_rows[strip + 1] += strip_rows[strip]
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        number_rows(lo, hi, order, nd, thresh, row_of, parent, anchored, strip_rows[strip])
    ends = np.zeros(n_strips, np.int64)      # end of each strip's entries (from cstart[lo])
    n_cross = np.zeros(n_strips, np.int64)   # its left pairs
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        nnz = cstart[lo]
        m = cstart[lo]
        col = u_col if strip == 0 else s_col
        val = u_val if strip == 0 else s_val
        for s in range(lo, hi):
            i = order[s]
            k = row_of[i]
            if k < 0:
                # a surface particle anchors its interacting non-surface neighbours
                for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
                    j = cnbr[a]
                    if row_of[j] >= 0:
                        if rank[j] < hi:
                            anchored[j] = 1
                        else:
                            cross_i[m] = -1
                            cross_j[m] = j
                            m += 1
                continue
            particle_of[k] = i
            u_start[k] = nnz
            ri = _find(parent, i)
            for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
                j = cnbr[a]
                kj = row_of[j]
                col[nnz] = kj
                val[nnz] = -wpair[a, 0]
                nnz += kj >= 0
                if kj < 0:
                    anchored[i] = 1
                elif rank[j] < hi:
                    ri = _join(parent, ri, j)
                else:
                    cross_i[m] = i
                    cross_j[m] = j
                    m += 1
            a_diag[k] = diag_c + nd_fluid[i]
            rhs[k] = src * (nd[i] - cfg.n0)
        ends[strip] = nnz
        n_cross[strip] = m - cstart[lo]
    for part in prange(n_strips):  # the later strips' entries after the strips before them
        off = ends[0]
        for strip in range(1, n_strips):
            lo, hi = strip_bounds(n, n_strips, strip)
            base = cstart[lo]
            shift = base - off
            r_lo, r_hi = strip_bounds(strip_rows[strip + 1] - strip_rows[strip], n_strips, part)
            for k in range(strip_rows[strip] + r_lo, strip_rows[strip] + r_hi):
                u_start[k] -= shift
            a_lo, a_hi = strip_bounds(ends[strip] - base, n_strips, part)
            for a in range(base + a_lo, base + a_hi):
                u_col[a - shift] = s_col[a]
                u_val[a - shift] = s_val[a]
            off += ends[strip] - base
    nnz = ends[0]
    for strip in range(1, n_strips):
        nnz += ends[strip] - cstart[strip_bounds(n, n_strips, strip)[0]]
    for strip in range(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for m in range(cstart[lo], cstart[lo] + n_cross[strip]):
            j = cross_j[m]
            if cross_i[m] < 0:
                anchored[j] = 1
            else:
                _link(parent, _find(parent, cross_i[m]), _find(parent, j))
    unanchored = count_unanchored(n, row_of, parent, anchored)
    n_rows = finish_system(cfg, n, order, cstart, cend, cnbr, nd, nd_fluid, wpair, row_of, parent,
                           anchored, system, counters, strip_rows[n_strips], nnz, unanchored)
    return n_rows


@njit(parallel=True, cache=True)
def build_pieces(n_rows, particle_of, parent, u_start, u_col, u_val, split_min, n_tasks_target, lab,
                 comp_of, comp_size, comp_seen, piece_of, perm, new_of, pstart, task_start, task_part,
                 cnt, n_start, n_mid, n_col, n_val, g_start, g_src, g_val):
    """Bodies (connected blocks of the matrix), their parts, and the system renumbered
    part by part, for pcg_par.

    parent is the union-find of the step's anchor check (pressure.classify*),
    whose roots are the bodies. A body of fewer than split_min rows is one
    part. A larger body is cut (list order, i.e. strips across the slope)
    into A, its first rows, and B; the rows of B coupled to A are its
    separator S, and the body's parts are A, B \\ S (no coupling between the
    two) and S; the cut makes A as large as B \\ S (below). Rows are
    renumbered part by part, keeping their order within a part (perm: old
    row of each new row, new_of its inverse): first every
    body's A, B \\ S or whole body, body by body (the main parts), then the
    separators. In that order the matrix's upper triangle is (n_start,
    n_col, n_val): a row's entries within its part first (in the old order,
    up to n_mid), then those to its body's separator; (g_start, g_src,
    g_val) lists, for each separator row, the entries from main rows into it
    (the same couplings, by the separator's side). The sweeps of different
    main parts touch different rows, so threads share them; a separator
    follows its body's main parts going down and precedes them going up.
    This is SSOR on the renumbered matrix, not block Jacobi. A body that is
    one part keeps its rows' order and each row's entries: its sweeps are
    the serial ones. The main parts are dealt to n_tasks_target tasks (one a
    thread) of about equal rows, largest part first to the least loaded task
    (task t's parts are task_part[task_start[t]:task_start[t + 1]], in part
    order); tasks do not change the numbers. Numba's prange hands each thread
    one contiguous block of its range, so a task a thread balances what a run
    of consecutive parts (the flow's bodies, largest near the inlet) would not.
    Returns (n_main, n_parts, n_tasks); part p is rows pstart[p]:pstart[p+1], and
    lab[p] is 1 when it belongs to a split body.
    """
    n_comp = 0
    for k in range(n_rows):
        lab[_find(parent, particle_of[k])] = -1
    for k in range(n_rows):
        root = _find(parent, particle_of[k])
        if lab[root] < 0:
            lab[root] = n_comp
            comp_size[n_comp] = 0
            n_comp += 1
        c = lab[root]
        comp_of[k] = c
        comp_size[c] += 1
    # main parts numbered body by body (comp_seen[c]: the first of body c), then separators
    n_main = 0
    n_split = 0
    for c in range(n_comp):
        comp_seen[c] = n_main
        if comp_size[c] >= split_min:
            n_main += 2
            n_split += 1
        else:
            n_main += 1
    n_parts = n_main + n_split
    s_of = cnt  # the separator part of each split body (cnt: deal_tasks' scratch at the end)
    sp = n_main
    for c in range(n_comp):
        if comp_size[c] >= split_min:
            s_of[c] = sp
            sp += 1
    # Each row's place in its body (idx_in_body, in row order); the rows of split bodies
    # (split_rows), and of the first halves of them (a_rows), each cut into n_chunks runs of
    # consecutive ones: the passes over their entries run a chunk a thread (in 3D such a
    # body has ~50 upper entries a row; five serial passes over them took 2.6 ms a solve at
    # 7,238 particles, 0.55 of the serial pcg there). The chunks change no number: every
    # array is written as one pass over the rows in order writes it, whatever the number of
    # chunks (tests/test_threads.py).
    idx_in_body = np.empty(n_rows, np.int64)
    split_rows = np.empty(n_rows, np.int64)
    a_rows = np.empty(n_rows, np.int64)
    n_split_rows = 0
    n_a_rows = 0
    for c in range(n_comp):
        lab[c] = 0  # reused: rows of body c seen so far
    for k in range(n_rows):
        c = comp_of[k]
        size = comp_size[c]
        idx_in_body[k] = lab[c]
        if size >= split_min:
            split_rows[n_split_rows] = k
            n_split_rows += 1
            if 2 * lab[c] < size:
                a_rows[n_a_rows] = k
                n_a_rows += 1
        lab[c] += 1
    n_chunks = max(1, min(n_tasks_target, n_split_rows))
    # The cut. B's rows coupled to A make the separator S, swept by one thread after A and
    # B \ S have been swept side by side; so A is cut to as many rows as B \ S, not to half
    # the body (a sphere's S in 3D is a fifth of its rows: at the middle row the thread of A
    # would sweep 0.5 of the rows while the other sweeps 0.3). first[j]: the first row of the
    # body's first half coupled to row j (its place in the body), found a chunk a thread, so
    # that the size of S is known for any cut within that half: S(cut) is the rows j >= cut
    # with first[j] < cut. Two corrections from the middle, cut = (size - |S(cut)| + 1) // 2.
    big = np.int64(1) << 62
    work = np.empty((n_chunks, n_rows + 1), np.int64)  # first touches here; cross counts below
    for ch in prange(n_chunks):
        for q in range(n_split_rows):
            work[ch, split_rows[q]] = big
        q_lo, q_hi = strip_bounds(n_a_rows, n_chunks, ch)
        for q in range(q_lo, q_hi):
            k = a_rows[q]
            ik = idx_in_body[k]
            for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):  # unsigned: no
                j = np.uint64(u_col[a])  # wraparound test (README "Speed")
                if work[ch, j] == big:  # rows come in order: the first touch is the least
                    work[ch, j] = ik
    first = np.empty(n_rows, np.int64)
    for q in prange(n_split_rows):
        k = split_rows[q]
        f = big
        for ch in range(n_chunks):
            f = min(f, work[ch, k])
        first[k] = f
    cut = np.empty(n_comp, np.int64)
    n_sep = np.zeros(n_comp, np.int64)
    for c in range(n_comp):
        cut[c] = (comp_size[c] + 1) // 2
    for _ in range(2):
        for c in range(n_comp):
            n_sep[c] = 0
        for q in range(n_split_rows):
            k = split_rows[q]
            c = comp_of[k]
            if idx_in_body[k] >= cut[c] and first[k] < cut[c]:
                n_sep[c] += 1
        for c in range(n_comp):
            if comp_size[c] >= split_min:
                cut[c] = max(np.int64(1), (comp_size[c] - n_sep[c] + 1) // 2)
    for k in range(n_rows):
        c = comp_of[k]
        if comp_size[c] < split_min:
            piece_of[k] = comp_seen[c]
        elif idx_in_body[k] < cut[c]:
            piece_of[k] = comp_seen[c]      # A
        elif first[k] < cut[c]:
            piece_of[k] = s_of[c]           # S
        else:
            piece_of[k] = comp_seen[c] + 1  # B \ S
    counting_sort(piece_of, n_rows, n_parts, pstart, comp_seen, perm)  # comp_seen: scratch
    for m in range(n_rows):
        new_of[perm[m]] = m
    # The renumbered upper triangle: per new row, entries in its part (n_mid of them), then
    # those to a separator. A whole body's rows keep their entries (a row a thread). In a
    # split body an entry across the cut (a main row and its separator's) belongs to the
    # main row, which for a separator row's entry is another row: counted a chunk a thread
    # into the chunk's own row of cross_cnt, so that a row's cross entries from chunk ch
    # follow those from the chunks before it, the order of one pass over the rows.
    for k in prange(n_rows):
        if comp_size[comp_of[k]] < split_min:
            n_mid[new_of[k]] = u_start[k + 1] - u_start[k]
    n_mid[n_rows] = 0
    cross_cnt = work
    cross_cnt[:, :] = 0
    for ch in prange(n_chunks):
        q_lo, q_hi = strip_bounds(n_split_rows, n_chunks, ch)
        for q in range(q_lo, q_hi):
            k = split_rows[q]
            mk = new_of[k]
            pk = piece_of[k]
            c_in = 0
            for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                j = np.uint64(u_col[a])
                if pk == piece_of[j]:
                    c_in += 1
                else:  # the entry is the main row's
                    cross_cnt[ch, min(mk, new_of[j])] += 1
            n_mid[mk] = c_in
    n_start[0] = 0
    for m in range(n_rows):
        c_m = 0
        for ch in range(n_chunks):
            c_m += cross_cnt[ch, m]
        n_start[m + 1] = n_start[m] + n_mid[m] + c_m
        b = n_start[m + 1] - c_m  # fill cursor of the cross entries, chunk by chunk
        for ch in range(n_chunks):
            c_ch = cross_cnt[ch, m]
            cross_cnt[ch, m] = b
            b += c_ch
    for k in prange(n_rows):
        if comp_size[comp_of[k]] < split_min:
            mk = new_of[k]
            b = n_start[mk]
            for a in range(u_start[k], u_start[k + 1]):
                n_col[b] = new_of[u_col[a]]
                n_val[b] = u_val[a]
                b += 1
            n_mid[mk] = b
    for ch in prange(n_chunks):
        q_lo, q_hi = strip_bounds(n_split_rows, n_chunks, ch)
        for q in range(q_lo, q_hi):
            k = split_rows[q]
            mk = new_of[k]
            pk = piece_of[k]
            b = n_start[mk]
            for a in range(np.uint64(u_start[k]), np.uint64(u_start[k + 1])):
                j = np.uint64(u_col[a])
                mj = new_of[j]
                if pk == piece_of[j]:
                    n_col[b] = mj
                    n_val[b] = u_val[a]
                    b += 1
                else:
                    lo = min(mk, mj)
                    e = cross_cnt[ch, lo]
                    n_col[e] = max(mk, mj)
                    n_val[e] = u_val[a]
                    cross_cnt[ch, lo] = e + 1
            n_mid[mk] = b
    # n_mid is now each row's end of the in-part entries (fill cursor); g: cross entries by
    # their separator row, in main-row order
    # (main rows a chunk a thread, as above: chunk ch's entries of a separator row after
    # those of the chunks before it, i.e. in main-row order)
    n_main_rows = pstart[n_main]
    cross_cnt[:, :] = 0
    for ch in prange(n_chunks):
        m_lo, m_hi = strip_bounds(n_main_rows, n_chunks, ch)
        for m in range(m_lo, m_hi):
            for a in range(np.uint64(n_mid[m]), np.uint64(n_start[m + 1])):
                cross_cnt[ch, n_col[a]] += 1
    g_start[0] = 0
    for s in range(n_rows):
        b = g_start[s]
        for ch in range(n_chunks):
            c_ch = cross_cnt[ch, s]
            cross_cnt[ch, s] = b
            b += c_ch
        g_start[s + 1] = b
    for ch in prange(n_chunks):
        m_lo, m_hi = strip_bounds(n_main_rows, n_chunks, ch)
        for m in range(m_lo, m_hi):
            for a in range(np.uint64(n_mid[m]), np.uint64(n_start[m + 1])):
                s = n_col[a]
                b = cross_cnt[ch, s]
                g_src[b] = m
                g_val[b] = n_val[a]
                cross_cnt[ch, s] = b + 1
    for p in range(n_parts):  # lab, reused: 1 for a part of a split body
        lab[p] = 0
    for k in range(n_rows):
        if comp_size[comp_of[k]] >= split_min:
            lab[piece_of[k]] = 1
    n_tasks = deal_tasks(pstart, n_main, n_tasks_target, cnt, task_start, task_part)
    return n_main, n_parts, n_tasks


@njit(cache=True)
def deal_tasks(pstart, n_parts, n_tasks_target, task_of, task_start, task_part):
    """Parts 0..n_parts-1 (rows pstart[p]:pstart[p + 1]) dealt to n_tasks_target tasks (one a
    thread), largest first to the least loaded (ties: the lower task, the lower part), then
    listed task by task in part order: task t's parts are task_part[task_start[t]:task_start[t
    + 1]]. task_of: scratch of n_parts. Returns the number of tasks."""
    n_tasks = max(1, min(n_tasks_target, n_parts))
    size = np.empty(n_parts, np.int64)
    for p in range(n_parts):
        size[p] = pstart[p] - pstart[p + 1]  # negated: argsort gives the largest first
    by_size = np.argsort(size, kind="mergesort")
    load = np.zeros(n_tasks, np.int64)
    for a in range(n_parts):
        p = by_size[a]
        best = 0
        for tk in range(1, n_tasks):
            if load[tk] < load[best]:
                best = tk
        load[best] += pstart[p + 1] - pstart[p]
        task_of[p] = best
    counting_sort(task_of, n_parts, n_tasks, task_start, load, task_part)  # load: scratch
    return n_tasks


# The sweeps of pcg_par over one part, rows lo:hi of the renumbered system. A main
# part's entries past n_mid go to its separator: read there (the separator is final
# or unused), never written; the separator receives them through (g_start, g_src,
# g_val) once every main part is done.

@njit(cache=True)
def _part_residual(lo, hi, n_start, n_mid, n_col, n_val, dtl, x, r, xh):
    """r -= (U + U^T) x within the part (scatter in row order), xhat = (Dt + U) x.

    The part helpers index rows and entries by unsigned integers (m = np.uint64(row)), as
    pressure.pcg does its entries: with a run-time bound the compiler cannot prove a signed
    index >= 0 and tests every access for a negative one (the threaded CG 356-368 -> 314-321
    us an iteration on one thread on a 9,698-row body, README)."""
    for row in range(lo, hi):
        m = np.uint64(row)
        s = 0.0
        xm = x[m]
        for a in range(np.uint64(n_start[m]), np.uint64(n_mid[m])):
            j = np.uint64(n_col[a])
            s += n_val[a] * x[j]
            r[j] -= n_val[a] * xm
        for a in range(np.uint64(n_mid[m]), np.uint64(n_start[m + ONE])):
            s += n_val[a] * x[np.uint64(n_col[a])]
        r[m] -= s
        xh[m] = dtl[m] * xm + s


@njit(cache=True)
def _gather(lo, hi, g_start, g_src, g_val, v, out):
    """out[s] -= sum of the entries from main rows into separator rows s, times v."""
    for row in range(lo, hi):
        s = np.uint64(row)
        acc = out[s]
        for b in range(np.uint64(g_start[s]), np.uint64(g_start[s + ONE])):
            acc -= g_val[b] * v[np.uint64(g_src[b])]
        out[s] = acc


@njit(cache=True)
def _part_forward_setup(lo, hi, n_start, n_mid, n_col, n_val, inv_dt, dtl, r, t, pv, e1, e2):
    """rhat = (Dt+L)^-1 r and bhat (into t) over the part; terms of rz and |bhat|^2."""
    for row in range(lo, hi):
        m = np.uint64(row)
        rk = r[m] * inv_dt[m]
        bk = t[m] * inv_dt[m]
        for a in range(np.uint64(n_start[m]), np.uint64(n_mid[m])):
            j = np.uint64(n_col[a])
            r[j] -= n_val[a] * rk
            t[j] -= n_val[a] * bk
        r[m] = rk
        t[m] = bk
        pk = dtl[m] * rk
        pv[m] = pk
        e1[m] = rk * pk
        e2[m] = bk * dtl[m] * bk


@njit(cache=True)
def _part_backward(lo, hi, it, beta, n_start, n_col, n_val, inv_dt, dtl, kk, r, pv, t, q):
    """p = Dt rhat + beta p, t = (Dt+U)^-1 p, q = p + (D - 2 Dt) t, rows of the part down."""
    for row in range(hi - 1, lo - 1, -1):
        m = np.uint64(row)
        pk = pv[m] if it == 1 else dtl[m] * r[m] + beta * pv[m]
        pv[m] = pk
        s0 = pk
        s1 = 0.0
        a = np.uint64(n_start[m])
        e = np.uint64(n_start[m + ONE])
        # the serial sweep's two partial sums: the same numbers for a whole body
        while a + ONE < e:
            s0 -= n_val[a] * t[np.uint64(n_col[a])]
            s1 -= n_val[a + ONE] * t[np.uint64(n_col[a + ONE])]
            a += TWO
        if a < e:
            s0 -= n_val[a] * t[np.uint64(n_col[a])]
        tk = (s0 + s1) * inv_dt[m]
        t[m] = tk
        q[m] = pk + kk[m] * tk


@njit(cache=True)
def _part_forward(lo, hi, keep_y, n_start, n_mid, n_col, n_val, inv_dt, pv, t, q, y, e1):
    """q <- (Dt+L)^-1 q + t = Ahat p over the part (y keeps (Dt+L)^-1 q for the
    separator when keep_y); terms of p.q."""
    for row in range(lo, hi):
        m = np.uint64(row)
        yk = q[m] * inv_dt[m]
        for a in range(np.uint64(n_start[m]), np.uint64(n_mid[m])):
            q[np.uint64(n_col[a])] -= n_val[a] * yk
        if keep_y:
            y[m] = yk
        qk = yk + t[m]
        q[m] = qk
        e1[m] = pv[m] * qk


@njit(cache=True)
def _part_upper_solve(lo, hi, n_start, n_col, n_val, inv_dt, v, out):
    for row in range(hi - 1, lo - 1, -1):
        m = np.uint64(row)
        s = v[m]
        for a in range(np.uint64(n_start[m]), np.uint64(n_start[m + ONE])):
            s -= n_val[a] * out[np.uint64(n_col[a])]
        out[m] = s * inv_dt[m]


@njit(cache=True)
def _part_sum(lo, hi, v):
    """v[lo:hi] summed in order."""
    s = 0.0
    for m in range(lo, hi):
        s += v[m]
    return s


@njit(cache=True)
def _part_update(lo, hi, alpha, xh, pv, r, q, dtl, e2):
    """x_hat += alpha p, r -= alpha q over the part; returns the sum of its r Dt r terms."""
    s = 0.0
    for m in range(lo, hi):
        xh[m] += alpha * pv[m]
        r0 = r[m] - alpha * q[m]
        r[m] = r0
        e = r0 * dtl[m] * r0
        e2[m] = e
        s += e
    return s


@njit(parallel=True, cache=True)
def pcg_par(n_rows, a_diag, b, x, omega, tol, max_iter, cg, vec, perm, new_of, pstart, split_part,
            n_main, n_parts, task_start, task_part, n_tasks, n_start, n_mid, n_col, n_val, g_start,
            g_src, g_val, e1, e2):
    """pressure.pcg on the renumbered system of build_pieces (see there and the module
    text); the serial numbers when no body is split. a_diag, b and x (start and answer)
    are by old row; the vectors inside, and the dot products' terms, by new row; the
    terms are summed in old row order, as pcg sums them. split_part[p]: part p belongs
    to a split body (its sweep keeps y for the separator)."""
    # With a body cut into parts (any_split) the numbers differ from pcg's anyway (another
    # row order for that body's SSOR), so the dot products are summed part by part, each
    # part's terms in its row order by the thread that made them, then the parts in order:
    # still the same on any number of threads, and no serial pass over every row while the
    # other threads wait (a wait past GOMP_SPINCOUNT puts them to sleep; woken, a thread
    # swept its part 1.5 times slower, on the 10^4 droplet's system). With no cut body the
    # sums are pcg's, in its row order: the serial numbers.
    any_split = n_parts > n_main
    part_sum = np.zeros(n_parts)
    dtl = cg[0]
    inv_dt = cg[1]
    kk = cg[2]
    r = cg[3]
    xh = cg[4]
    pv = cg[5]
    q = cg[6]
    t = cg[7]
    xn = vec[0]
    y = vec[1]
    for m in prange(n_rows):
        k = perm[m]
        d = a_diag[k]
        xm = x[k]
        xn[m] = xm
        dtl[m] = d / omega
        inv_dt[m] = omega / d
        kk[m] = d - 2.0 * dtl[m]
        r[m] = b[k] - d * xm
        t[m] = b[k]
    for task in prange(n_tasks):
        for a in range(task_start[task], task_start[task + 1]):
            p = task_part[a]
            _part_residual(pstart[p], pstart[p + 1], n_start, n_mid, n_col, n_val, dtl, xn, r, xh)
    for p in range(n_main, n_parts):  # separators: few and small, on this thread
        _gather(pstart[p], pstart[p + 1], g_start, g_src, g_val, xn, r)
        _part_residual(pstart[p], pstart[p + 1], n_start, n_mid, n_col, n_val, dtl, xn, r, xh)
    for task in prange(n_tasks):
        for a in range(task_start[task], task_start[task + 1]):
            p = task_part[a]
            _part_forward_setup(pstart[p], pstart[p + 1], n_start, n_mid, n_col, n_val, inv_dt,
                                dtl, r, t, pv, e1, e2)
    for p in range(n_main, n_parts):
        _gather(pstart[p], pstart[p + 1], g_start, g_src, g_val, r, r)
        _gather(pstart[p], pstart[p + 1], g_start, g_src, g_val, t, t)
        _part_forward_setup(pstart[p], pstart[p + 1], n_start, n_mid, n_col, n_val, inv_dt,
                            dtl, r, t, pv, e1, e2)
    rz = 0.0
    bnorm2 = 0.0
    for k in range(n_rows):  # terms by new row, summed in old row order
        m = new_of[k]
        rz += e1[m]
        bnorm2 += e2[m]
    lim2 = tol * tol * bnorm2
    its = 0
    if rz > lim2 and bnorm2 > 0.0:
        its = -1
        beta = 0.0
        for it in range(1, max_iter + 1):
            for p in range(n_main, n_parts):
                _part_backward(pstart[p], pstart[p + 1], it, beta, n_start, n_col, n_val, inv_dt,
                               dtl, kk, r, pv, t, q)
            # a main part's forward sweep needs its own backward sweep alone: one region
            for task in prange(n_tasks):
                for a in range(task_start[task], task_start[task + 1]):
                    p = task_part[a]
                    _part_backward(pstart[p], pstart[p + 1], it, beta, n_start, n_col, n_val,
                                   inv_dt, dtl, kk, r, pv, t, q)
                    _part_forward(pstart[p], pstart[p + 1], split_part[p] != 0, n_start, n_mid,
                                  n_col, n_val, inv_dt, pv, t, q, y, e1)
                    if any_split:
                        part_sum[p] = _part_sum(pstart[p], pstart[p + 1], e1)
            for p in range(n_main, n_parts):
                _gather(pstart[p], pstart[p + 1], g_start, g_src, g_val, y, q)
                _part_forward(pstart[p], pstart[p + 1], False, n_start, n_mid, n_col, n_val, inv_dt,
                              pv, t, q, y, e1)
                part_sum[p] = _part_sum(pstart[p], pstart[p + 1], e1)
            if any_split:
                pq = _part_sum(0, n_parts, part_sum)
            else:
                pq = 0.0
                for k in range(n_rows):
                    pq += e1[new_of[k]]
            alpha = rz / pq
            # each part's rows updated by the thread that swept them (element by element: the
            # same numbers on any thread), with its sum of r Dt r
            for task in prange(n_tasks):
                for a in range(task_start[task], task_start[task + 1]):
                    p = task_part[a]
                    part_sum[p] = _part_update(pstart[p], pstart[p + 1], alpha, xh, pv, r, q,
                                               dtl, e2)
            for p in range(n_main, n_parts):
                part_sum[p] = _part_update(pstart[p], pstart[p + 1], alpha, xh, pv, r, q, dtl, e2)
            if any_split:
                rz_new = _part_sum(0, n_parts, part_sum)
            else:
                rz0 = 0.0
                rz1 = 0.0
                for k in range(0, n_rows - 1, 2):
                    rz0 += e2[new_of[k]]
                    rz1 += e2[new_of[k + 1]]
                if n_rows % 2:
                    rz0 += e2[new_of[n_rows - 1]]
                rz_new = rz0 + rz1
            if not np.isfinite(rz_new):
                return -2
            if rz_new <= lim2:
                its = it
                break
            beta = rz_new / rz
            rz = rz_new
    for p in range(n_main, n_parts):
        _part_upper_solve(pstart[p], pstart[p + 1], n_start, n_col, n_val, inv_dt, xh, xn)
    for task in prange(n_tasks):
        for a in range(task_start[task], task_start[task + 1]):
            p = task_part[a]
            _part_upper_solve(pstart[p], pstart[p + 1], n_start, n_col, n_val, inv_dt, xh, xn)
    for m in prange(n_rows):
        x[perm[m]] = xn[m]
    return its


@njit(parallel=True, cache=True)
def correct_par(cfg, pos, vel, n, order, cstart, cend, cnbr, wpair, press, wall_d, wall_nx, wall_ny,
                wall_nz, wall_on, dvel, grad, pmin, rank, bstart, bsrc, n_strips):
    """pressure.correct on threads, the same numbers.

    Sweep 1, a strip of ranks a thread (forces.pair_forces_par says how): the
    serial sweep of the step's compact list within the strip (S, C and the
    minimum pressure, grad and pmin as in pressure.correct), each particle
    started with what earlier strips' rows give it: -P_i c_ij, -c_ij and the
    minimum with P_i, recomputed from its boundary pairs by the row's
    expressions at the positions of number_density_par (a slot is in the
    compact list exactly when 0 < r < re; its 1/r the same bits as the
    list's). Sweep 2: the velocity change, eq. 13's push, and the move (after
    every strip has read the positions). In 3D (cfg.dim == 3) grad's slots 4
    and 5 hold S_z and C_z. grad and pmin are indexed by rank here (each strip
    its own block of memory).
    """
    l0 = cfg.l0
    re = cfg.re_grad * l0
    inv_re = 1.0 / re
    re_n = cfg.re * l0  # number density's cut-off: the pairs interacting at r*
    re_n2 = re_n * re_n
    three = cfg.dim == 3
    coef = -cfg.dt / cfg.rho * float(cfg.dim) / cfg.n0_grad
    h = cfg.h_wall * l0
    dt = cfg.dt
    for strip in prange(n_strips):
        lo, hi = strip_bounds(n, n_strips, strip)
        for t in range(lo, hi):
            j = order[t]
            xj = pos[j, 0]
            yj = pos[j, 1]
            zj = pos[j, 2] if three else 0.0
            g0 = 0.0
            g1 = 0.0
            g2 = 0.0
            g3 = 0.0
            g4 = 0.0
            g5 = 0.0
            pm = press[j]
            for b in range(np.uint64(bstart[t]), np.uint64(bstart[t + 1])):
                i = np.uint64(bsrc[b])
                dx = xj - pos[i, 0]
                dy = yj - pos[i, 1]
                r2 = dx * dx + dy * dy
                dz = 0.0
                if three:
                    dz = zj - pos[i, 2]
                    r2 += dz * dz
                if not (r2 < re_n2 and r2 > 0.0):
                    continue
                inv_r = 1.0 / r2 ** 0.5
                inside = inv_r > inv_re
                inv_r = inv_r if inside else inv_re
                pi = press[i]
                f = (re * inv_r - 1.0) * inv_r * inv_r
                ex = f * dx
                ey = f * dy
                g0 -= pi * ex
                g1 -= pi * ey
                g2 -= ex
                g3 -= ey
                if three:
                    ez = f * dz
                    g4 -= pi * ez
                    g5 -= ez
                pm = min(pm, within_or_inf(pi, inside))
            grad[t, 0] = g0
            grad[t, 1] = g1
            grad[t, 2] = g2
            grad[t, 3] = g3
            if three:
                grad[t, 4] = g4
                grad[t, 5] = g5
            pmin[t] = pm
        for s in range(lo, hi):
            i = order[s]
            pi = press[i]
            xi = pos[i, 0]
            yi = pos[i, 1]
            zi = pos[i, 2] if three else 0.0
            pmin_i = pmin[s]
            sx = 0.0
            sy = 0.0
            sz = 0.0
            cx = 0.0
            cy = 0.0
            cz = 0.0
            for a in range(np.uint64(cstart[s]), np.uint64(cend[s])):
                inv_r = wpair[a, 1]
                inside = inv_r > inv_re
                inv_r = inv_r if inside else inv_re
                j = np.uint64(cnbr[a])
                pj = press[j]
                f = (re * inv_r - 1.0) * inv_r * inv_r
                ex = f * (pos[j, 0] - xi)
                ey = f * (pos[j, 1] - yi)
                sx += pj * ex
                sy += pj * ey
                cx += ex
                cy += ey
                ez = 0.0
                if three:
                    ez = f * (pos[j, 2] - zi)
                    sz += pj * ez
                    cz += ez
                pmin_i = min(pmin_i, within_or_inf(pj, inside))
                tj = rank[j]
                if tj < hi:
                    grad[tj, 0] -= pi * ex
                    grad[tj, 1] -= pi * ey
                    grad[tj, 2] -= ex
                    grad[tj, 3] -= ey
                    if three:
                        grad[tj, 4] -= pi * ez
                        grad[tj, 5] -= ez
                    pmin[tj] = min(pmin[tj], within_or_inf(pi, inside))
            grad[s, 0] += sx
            grad[s, 1] += sy
            grad[s, 2] += cx
            grad[s, 3] += cy
            if three:
                grad[s, 4] += sz
                grad[s, 5] += cz
            pmin[s] = pmin_i
    for i in prange(n):  # by particle: each thread writes its own block of dvel
        t = rank[i]
        dvel[i, 0] = coef * (grad[t, 0] - pmin[t] * grad[t, 2])
        dvel[i, 1] = coef * (grad[t, 1] - pmin[t] * grad[t, 3])
        if three:
            dvel[i, 2] = coef * (grad[t, 4] - pmin[t] * grad[t, 5])
    add_wall_push(n, h, dt, wall_d, wall_nx, wall_ny, wall_nz, wall_on, dvel)
    for i in prange(n):
        vel[i, 0] += dvel[i, 0]
        vel[i, 1] += dvel[i, 1]
        pos[i, 0] += dt * dvel[i, 0]
        pos[i, 1] += dt * dvel[i, 1]
        if three:
            vel[i, 2] += dvel[i, 2]
            pos[i, 2] += dt * dvel[i, 2]


@njit(parallel=True, cache=True)
def solve_pressure_par(cfg, n, n_rows, system, press, press_raw, counters, parent, pw, pairs, split_min,
                       n_tasks_target):
    """pressure.solve_pressure with pcg_par; system is the step's pressure.PoissonSystem, pw
    and pairs the threaded step's work (timestep.ParWork, timestep.ParPairs)."""
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    particle_of = system.particle_of
    x = system.x
    if n_rows == 0:
        for i in prange(n):
            press[i] = 0.0
            press_raw[i] = 0.0
        return True
    for k in prange(n_rows):
        x[k] = press_raw[particle_of[k]]  # warm start from the previous step
    n_col, g_src = pairs.pint[1], pairs.pint[2]
    n_val, g_val = pairs.pfl[0], pairs.pfl[1]
    if cfg.cg_per_body:  # one pcg a body on the threads (the serial per-body numbers)
        n_bodies = label_bodies(n_rows, particle_of, parent, pw.lab, pw.comp_of)
        if n_bodies > 1:  # one body: cut and solved as below, as without cg_per_body
            ok = pcg_bodies_par(cfg, n_rows, n_bodies, system, pw, n_col, n_val, n_tasks_target,
                                counters)
            if ok:
                _write_pressure(cfg, n, n_rows, x, particle_of, press, press_raw)
            return ok
    if n_rows < split_min and label_bodies(n_rows, particle_of, parent, pw.lab, pw.comp_of) == 1:
        # one body, whole: pcg_par would sweep it on one thread in pcg's order, after a copy
        # of the matrix part by part (0.3 ms a solve for the 3D sphere of 3,706 particles);
        # pcg itself gives the same numbers
        its = pcg(n_rows, u_start, u_col, u_val, system.a_diag, system.rhs, x, cfg.ssor_omega,
                  cfg.cg_tol, cfg.cg_max_iter, system.cg)
    else:
        n_main, n_parts, n_tasks = build_pieces(n_rows, particle_of, parent, u_start, u_col, u_val,
                                                split_min, n_tasks_target, pw.lab, pw.comp_of,
                                                pw.comp_size, pw.comp_seen, pw.piece_of, pw.perm,
                                                pw.new_of, pw.pstart, pw.task_start, pw.task_part,
                                                pw.cnt, pw.n_start, pw.n_mid, n_col, n_val,
                                                pw.g_start, g_src, g_val)
        its = pcg_par(n_rows, system.a_diag, system.rhs, x, cfg.ssor_omega, cfg.cg_tol,
                      cfg.cg_max_iter, system.cg, pw.vec, pw.perm, pw.new_of, pw.pstart, pw.lab,
                      n_main, n_parts, pw.task_start, pw.task_part, n_tasks, pw.n_start, pw.n_mid,
                      n_col, n_val, pw.g_start, g_src, g_val, pw.terms[0], pw.terms[1])
    if its == -2:
        return False
    _count_solve(cfg, its, counters)
    _write_pressure(cfg, n, n_rows, x, particle_of, press, press_raw)
    return True


@njit(parallel=True, cache=True)
def _write_pressure(cfg, n, n_rows, x, particle_of, press, press_raw):
    """press (clamped, when asked) and press_raw (the next warm start) from the rows' x."""
    for i in prange(n):
        press[i] = 0.0
        press_raw[i] = 0.0
    for k in prange(n_rows):
        v = x[k]
        press_raw[particle_of[k]] = v
        if cfg.clamp_negative_pressure and v < 0.0:
            v = 0.0
        press[particle_of[k]] = v


@njit(parallel=True, cache=True)
def pcg_bodies_par(cfg, n_rows, n_bodies, system, pw, n_col, n_val, n_tasks_target, counters):
    """pressure.pcg_by_body on threads: one pcg a body, a task's bodies on one thread with no
    barrier between (pw.comp_of: the body of each row, from bodies.label_bodies). The rows
    are grouped body by body (bodies.body_rows); each task builds its own bodies' blocks
    (bodies.body_block, as the serial solve does) and solves them, so each body's
    pcg is the serial per-body one, bit for bit. Counts the solves; returns False on a
    non-finite residual. n_col, n_val: scratch as long as the matrix."""
    u_start, u_col, u_val = system.u_start, system.u_col, system.u_val
    body_of, bstart, perm, new_of, n_start = pw.comp_of, pw.pstart, pw.perm, pw.new_of, pw.n_start
    xn, dn, bn = pw.vec[0], pw.terms[0], pw.terms[1]
    task_start, task_part = pw.task_start, pw.task_part
    a_diag, rhs, x = system.a_diag, system.rhs, system.x
    its_of = pw.comp_size  # pcg's return per body
    body_rows(n_rows, n_bodies, body_of, u_start, bstart, pw.comp_seen, perm, new_of, n_start)
    n_tasks = deal_tasks(bstart, n_bodies, n_tasks_target, pw.cnt, task_start, task_part)
    for task in prange(n_tasks):
        rows = 0
        for a in range(task_start[task], task_start[task + 1]):
            b = task_part[a]
            rows = max(rows, bstart[b + 1] - bstart[b])
        cg = np.empty((8, rows))
        for a in range(task_start[task], task_start[task + 1]):
            b = task_part[a]
            lo = bstart[b]
            hi = bstart[b + 1]
            body_block(lo, hi, perm, new_of, n_start, u_start, u_col, u_val, a_diag, rhs, x, n_col,
                       n_val, dn, bn, xn)
            its_of[b] = pcg(hi - lo, n_start[lo:hi + 1], n_col, n_val, dn[lo:hi], bn[lo:hi],
                            xn[lo:hi], cfg.ssor_omega, cfg.cg_tol, cfg.cg_max_iter, cg)
    for b in range(n_bodies):
        if its_of[b] == -2:
            return False
        _count_solve(cfg, its_of[b], counters)
    for m in prange(n_rows):
        x[perm[m]] = xn[m]
    return True
