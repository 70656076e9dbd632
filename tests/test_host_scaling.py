"""mps.tools.host_scaling: a ratio for every loop and pair on 2 threads (in a child process:
the test session keeps numba on one thread), and a clear refusal of a bad thread count."""

import os
import re
import subprocess
import sys

import numba
import pytest

from mps.tools import host_scaling as H


def test_every_loop_gives_one_finite_ratio_a_pair_on_two_threads():
    env = dict(os.environ, NUMBA_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-m", "mps.tools.host_scaling", "--pairs", "2"], env=env,
                         capture_output=True, text=True, timeout=300, check=True).stdout
    lines = out.strip().splitlines()
    assert [ln.split(" 1 thread")[0].strip() for ln in lines] == [
        "compute, L1-resident", "stream, 4 MB", "stream, 16 MB"]
    for ln in lines:
        pairs = [float(x) for x in re.search(r"pairs (.*)\)", ln).group(1).split(", ")]
        assert len(pairs) == 2
        # two threads are never more than a few times faster, nor ten times slower
        assert all(0.1 < x < 4.0 for x in pairs), ln


def test_a_thread_count_the_host_has_not_is_refused():
    with pytest.raises(ValueError, match="thread"):
        H.measure(pairs=1, threads=numba.config.NUMBA_NUM_THREADS + 1)
    with pytest.raises(ValueError, match="thread"):
        H.measure(pairs=1, threads=1)
