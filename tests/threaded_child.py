"""What the threaded-step tests' child processes share (tests/test_threads.py,
tests/test_par3d.py): the child runs with two numba threads (conftest keeps the test
session on one); PAR_MIN_PARTICLES = 1 makes small runs take the threaded step;
`same` compares two runs' variables to the bit (wall times aside) and `threaded` runs
a function with the threaded step on 2 threads, or on 1 (one_thread=True)."""

CHILD_PRELUDE = r"""
import sys
import numpy as np
import mps.simulation as S
import mps.pressure_par as PP
S.PAR_MIN_PARTICLES = 1
orig = S.set_threads

def same(a, b):
    for name in a.data_vars:
        if name in ("wall_time_s", "particle_steps_per_s"):
            continue
        x, y = a[name].values, b[name].values
        assert x.shape == y.shape and np.array_equal(x, y, equal_nan=True), name

def threaded(fn, one_thread=False):
    S.set_threads = (lambda k: (orig(1), 1)[1]) if one_thread else orig
    try:
        return fn()
    finally:
        S.set_threads = orig
"""


def child_env(threads=2):
    """The environment of a child that runs the threaded step on `threads` numba threads.
    GOMP_SPINCOUNT=0: a thread that waits at a barrier sleeps at once instead of spinning
    (mps.timestep sets 30000 for speed). These children test numbers, not speed, and beside
    the suite's other worker a spinning thread holds the core its partner needs: the child
    of test_threads.py took 92.6 s with one core busy, 16.0 s with 0 (2026-12-25, one run
    each); the numbers are the same either way (the tests compare them to the bit)."""
    import os
    return dict(os.environ, NUMBA_NUM_THREADS=str(threads), GOMP_SPINCOUNT="0")
