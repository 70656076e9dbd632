"""What this host gives a second thread right now: two fixed loops on 1 and on 2 threads.

    python -m mps.tools.host_scaling [--pairs 12] [--threads 2]

Before reading a thread speed-up of the step (`mps bench --scaling`, README
"Threads"), ask the host: a compute-bound loop (square roots of data that
stay in the L1 cache) and a streaming loop (b = 1.0001 a + b over 4 MB and
16 MB, beyond a core's L2 cache, as the step's pair and CG sweeps are at
10^4 particles) are timed on 1 thread and on --threads threads, alternated
--pairs times, each timing about 0.1 s. Printed: the ratio 1-thread time /
N-thread time pair by pair, and its median and range. N cores that are
yours give about N on both; a host that shares its cache and memory with
other work gives about N on the first and less, and varying, on the second,
which is what a threaded step made of such sweeps then sees.
"""

import argparse
import time

import numba
import numpy as np
from numba import njit, prange


@njit(parallel=True, cache=True)
def _compute(a, out, reps, parts):
    for t in prange(parts):
        lo = t * a.shape[0] // parts
        hi = (t + 1) * a.shape[0] // parts
        s = 0.0
        for r in range(reps):
            for i in range(lo, hi):
                s += np.sqrt(a[i] + r)
        out[t] = s


@njit(parallel=True, cache=True)
def _stream(a, b, reps, parts):
    for t in prange(parts):
        lo = t * a.shape[0] // parts
        hi = (t + 1) * a.shape[0] // parts
        for _ in range(reps):
            for i in range(lo, hi):
                b[i] = a[i] * 1.0001 + b[i]


def _ratios(run, pairs, threads):
    run(1)  # compile or load, and warm the data
    out = []
    for _ in range(pairs):
        numba.set_num_threads(1)
        t0 = time.perf_counter()
        run(1)
        t1 = time.perf_counter() - t0
        numba.set_num_threads(threads)
        t0 = time.perf_counter()
        run(1)
        out.append(t1 / (time.perf_counter() - t0))
    return out


def measure(pairs=12, threads=2):
    """{loop name: [1-thread / threads-thread time, pair by pair]}."""
    most = numba.config.NUMBA_NUM_THREADS
    if most < 2:
        raise ValueError(f"needs a second thread; numba has NUMBA_NUM_THREADS={most} here")
    if not 2 <= threads <= most:
        raise ValueError(f"threads must be 2..{most} on this host, got {threads}")
    rng = np.random.default_rng(0)
    small = rng.random(20_000)
    out = np.zeros(threads)
    res = {"compute, L1-resident": _ratios(lambda _k: _compute(small, out, 400, threads), pairs,
                                           threads)}
    for mb, reps in ((4, 160), (16, 40)):
        a = rng.random(mb * 1_000_000 // 16)
        b = np.zeros_like(a)
        res[f"stream, {mb} MB"] = _ratios(lambda _k, a=a, b=b, reps=reps: _stream(a, b, reps, threads),
                                          pairs, threads)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=12, help="alternated 1-thread / N-thread pairs")
    ap.add_argument("--threads", type=int, default=2, help="N (default 2)")
    a = ap.parse_args(argv)
    if a.pairs < 1:
        ap.error(f"--pairs must be >= 1, got {a.pairs}")
    try:
        res = measure(a.pairs, a.threads)
    except ValueError as e:
        ap.error(str(e))
    for name, r in res.items():
        print(f"{name:<22} 1 thread / {a.threads}: median {np.median(r):.2f} "
              f"(range {min(r):.2f}-{max(r):.2f}; pairs {', '.join(f'{x:.2f}' for x in r)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
