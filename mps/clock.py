"""A cheap clock for compiled code: the CPU's cycle counter.

`cycles()` reads LLVM's readcyclecounter (the TSC on x86: constant-rate on
any CPU with the constant_tsc flag, which `mps profile` checks), about 10 ns
a read; a clock read through numba's objmode costs about a microsecond and,
worse, disturbs the caches of the code it times. `cycles_per_second()`
calibrates it against time.perf_counter.
"""

import time

from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def _readcyclecounter(typingctx):
    sig = types.uint64()

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])

    return sig, codegen


@njit(cache=True)
def cycles():
    """The cycle counter as float64 (exact below 2**53 cycles, about 40 days at 2.6 GHz)."""
    return float(_readcyclecounter())


def cycles_per_second(duration_s=0.1):
    """Counter ticks per second, measured against perf_counter over duration_s."""
    cycles()
    c0, t0 = cycles(), time.perf_counter()
    while time.perf_counter() - t0 < duration_s:
        pass
    c1, t1 = cycles(), time.perf_counter()
    return (c1 - c0) / (t1 - t0)


def constant_rate():
    """True/False when /proc/cpuinfo says whether the counter runs at a constant
    rate (flag constant_tsc), None where that cannot be read (not Linux x86)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return "constant_tsc" in line.split()
    except OSError:
        pass
    return None
