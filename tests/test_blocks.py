"""Pair loops in blocks (mps/blocks.py): the blocks cover the rows, and the blocked pair
forces and number density give the one-loop form's numbers to the bit."""

import math

import numpy as np
import pytest

from mps.api import make_params
from mps.blocks import PAIR_BLOCK, block_buffer, block_capacity, block_end
from mps.forces import pair_forces
from mps.neighbours import build_list
from mps.pressure import number_density
from mps.simulation import Simulation
from mps.wall import flat_wall, plane_wall


def _blocks(start, lo, hi):
    cap = block_capacity(lo, hi, start)
    out, s0 = [], lo
    while s0 < hi:
        s1 = block_end(start, s0, hi, cap)
        out.append((s0, s1))
        s0 = s1
    return cap, out


def test_blocks_cover_the_rows_and_fit_their_buffer():
    rng = np.random.default_rng(0)
    lengths = rng.integers(0, 90, size=300)
    lengths[[17, 200]] = (PAIR_BLOCK + 40, 3)   # one row longer than a block
    start = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    for lo, hi in ((0, 300), (40, 211), (17, 18)):
        cap, blocks = _blocks(start, lo, hi)
        assert cap == (PAIR_BLOCK + 40 if lo <= 17 < hi else PAIR_BLOCK)
        assert blocks[0][0] == lo and blocks[-1][1] == hi
        assert all(b[1] == c[0] for b, c in zip(blocks[:-1], blocks[1:], strict=True))  # no gap
        for s0, s1 in blocks:
            assert s1 > s0
            assert start[s1] - start[s0] <= cap
            # greedy: the next row would not have fitted
            assert s1 == hi or start[s1 + 1] - start[s0] > cap


def _state(dim, n, seed):
    rng = np.random.default_rng(seed)
    p = make_params(0.5, 15.0, dim=dim)
    l0 = p.l0_m
    side = int(math.ceil(n ** (1 / dim)))
    g = np.stack(np.meshgrid(*[np.arange(side)] * dim, indexing="ij"), -1).reshape(-1, dim)[:n]
    pos = (g + rng.uniform(-0.3, 0.3, size=g.shape)) * l0
    pos[:, 1] += 2 * l0
    pos[5] = pos[6]   # a pair at r = 0: evaluated at r = re, where its terms vanish
    vel = rng.normal(0.0, 0.1, size=pos.shape)
    sim = Simulation(p, pos, plane_wall() if dim == 3 else flat_wall(-1.0, 1.0), velocities=vel)
    cut = (p.numerics.re + 0.5) * l0
    order, keys, start = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n + 1, np.int64)
    nbr = build_list(sim.pos, n, cut, np.zeros_like(sim.pos), order, keys, start, np.zeros(200 * n, np.int64))
    return sim, order, start, nbr


def _pair_forces_one_loop(cfg, pos, vel, n, order, start, nbr):
    """The one-loop form (before the blocks), in Python: the same expressions in the same order."""
    re, l0, three = cfg.re * cfg.l0, cfg.l0, cfg.dim == 3
    out = np.zeros((n, 6 if three else 4))
    for s in range(n):
        i = order[s]
        acc = [0.0] * out.shape[1]
        for a in range(start[s], start[s + 1]):
            j = nbr[a]
            d = [pos[i, c] - pos[j, c] for c in range(cfg.dim)]
            r2 = d[0] * d[0] + d[1] * d[1]
            if three:
                r2 += d[2] * d[2]
            r = math.sqrt(r2) if 0.0 < r2 < re * re else re
            inv_r = 1.0 / r
            w = re * inv_r - 1.0
            f = cfg.c_ff * (r - l0) * (r - re) * inv_r
            terms = [w * (vel[j, 0] - vel[i, 0]), w * (vel[j, 1] - vel[i, 1]), f * d[0], f * d[1]]
            if three:
                terms += [w * (vel[j, 2] - vel[i, 2]), f * d[2]]
            for c, t in enumerate(terms):
                acc[c] += t
                out[j, c] -= t
        out[i] += acc
    return out


def _density_one_loop(cfg, pos, n, order, start, nbr):
    re = cfg.re * cfg.l0
    nd = np.zeros(n)
    compact = []
    for s in range(n):
        i = order[s]
        w_sum = 0.0
        for a in range(start[s], start[s + 1]):
            j = nbr[a]
            d = [pos[j, c] - pos[i, c] for c in range(cfg.dim)]
            r2 = d[0] * d[0] + d[1] * d[1]
            if cfg.dim == 3:
                r2 += d[2] * d[2]
            r = math.sqrt(min(r2, re * re) + (r2 == 0.0) * re * re)
            inv_r = 1.0 / r
            w = re * inv_r - 1.0
            w_sum += w
            nd[j] += w
            if 0.0 < r2 < re * re:
                compact.append((s, j, w, inv_r))
        nd[i] += w_sum
    return nd, compact


@pytest.mark.parametrize("dim,n", [(2, 900), (3, 512)])
def test_blocked_pair_loops_equal_the_one_loop_form(dim, n):
    sim, order, start, nbr = _state(dim, n, seed=dim)
    cfg = sim.cfg
    _, blocks = _blocks(start, 0, n)
    assert len(blocks) > 3, "the case must span several blocks"
    ref = _pair_forces_one_loop(cfg, sim.pos, sim.vel, n, order, start, nbr)
    for blk in (None, sim.work.pair_block):   # a buffer of its own, or the step's work array
        sums = np.full((n, 2 * dim), np.nan)
        pair_forces(cfg, sim.pos, sim.vel, n, order, start, nbr, sums, blk)
        assert np.array_equal(sums, ref)

    nd, nd_fluid = np.zeros(n), np.zeros(n)
    wpair, cstart, cnbr = np.zeros((len(nbr), 2)), np.zeros(n + 1, np.int64), np.zeros(len(nbr), np.int64)
    wall_d, wall_on = np.ones(n), np.zeros(n, np.bool_)
    number_density(cfg, sim.pos, n, order, start, nbr, wall_d, wall_on, sim.z_tab, nd, nd_fluid, wpair,
                   cstart, cnbr)
    nd_ref, compact = _density_one_loop(cfg, sim.pos, n, order, start, nbr)
    assert np.array_equal(nd_fluid, nd_ref) and np.array_equal(nd, nd_ref)
    m = cstart[n]
    assert m == len(compact)
    rows = np.repeat(np.arange(n), np.diff(cstart))
    assert np.array_equal(rows, [c[0] for c in compact])
    assert np.array_equal(cnbr[:m], [c[1] for c in compact])
    assert np.array_equal(wpair[:m, 0], [c[2] for c in compact])
    assert np.array_equal(wpair[:m, 1], [c[3] for c in compact])


def test_the_block_buffer_is_the_work_array_when_it_fits():
    work = np.zeros((6, PAIR_BLOCK))
    assert block_buffer(work, 4, PAIR_BLOCK) is work
    bigger = block_buffer(work, 6, PAIR_BLOCK + 1)   # a row longer than a block: its own buffer
    assert bigger is not work and bigger.shape == (6, PAIR_BLOCK + 1)
    assert block_buffer(None, 3, 10).shape == (3, 10)
