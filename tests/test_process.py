"""mps.process: a job process hides its long-lived objects from the garbage collector,
and still collects the garbage it makes afterwards."""
import os
import subprocess
import sys

SCRIPT = """
import gc, weakref
import numpy
from mps.process import freeze_long_lived
before = gc.get_freeze_count()
freeze_long_lived()
frozen = gc.get_freeze_count()
class Node:
    pass
a = Node(); b = Node(); a.other = b; b.other = a   # a cycle made after the freeze
probe = weakref.ref(a)
del a, b
gc.collect()
print(before, frozen, probe() is None)
"""


def test_freeze_hides_what_lives_and_collects_later_garbage():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True)
    before, frozen, collected = out.stdout.split()
    assert int(before) == 0
    assert int(frozen) > 1000          # numpy's and the interpreter's objects, now out of sight
    assert collected == "True"         # new garbage is still collected


def test_console_entry_runs_the_command():
    out = subprocess.run([sys.executable, "-c", "import sys; from mps.cli import console_main; "
                          "sys.argv = ['mps', 'constants']; sys.exit(console_main())"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "n0(re=3.1)" in out.stdout


def test_console_entry_quiet_when_the_reader_leaves():
    # `mps constants | head -1`: the reader is gone before the command writes (a pipe whose
    # read end is closed); no BrokenPipeError traceback, exit status 1
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        out = subprocess.run([sys.executable, "-c", "import sys; from mps.cli import console_main; "
                              "sys.argv = ['mps', 'constants']; sys.exit(console_main())"],
                             stdout=write_end, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write_end)
    assert "Traceback" not in out.stderr, out.stderr
    assert out.returncode == 1


def _job(body):
    return subprocess.run([sys.executable, "-c", "from mps.process import quiet_interrupt\n"
                           "quiet_interrupt('job.py')\n" + body], capture_output=True, text=True)


def test_a_job_stopped_by_ctrl_c_says_one_line_and_exits_130():
    out = _job("raise KeyboardInterrupt")
    assert out.returncode == 130
    assert out.stderr == "job.py: interrupted; no output written for the unfinished job\n"


def test_a_jobs_other_errors_keep_their_traceback():
    out = _job("raise ValueError('a real error')")
    assert out.returncode == 1
    assert "Traceback" in out.stderr and "ValueError: a real error" in out.stderr


def test_every_workflow_script_is_quiet_when_interrupted():
    from pathlib import Path
    scripts = sorted((Path(__file__).resolve().parents[1] / "workflow" / "scripts").glob("*.py"))
    assert scripts
    for path in scripts:
        text = path.read_text()
        assert f'quiet_interrupt("{path.name}")' in text, path.name
