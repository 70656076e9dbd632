"""Ctrl-C during a run (mps/interrupts.py): held until the compiled call returns, then a
clean KeyboardInterrupt between two steps; `mps` exits 130 and writes nothing. Before,
SIGINT inside a compiled step loop killed the process (segmentation fault, rc 139)."""
import os
import signal
import subprocess
import sys

import numpy as np

from mps import simulation
from mps.api import make_params
from mps.interrupts import deferred_interrupts
from mps.scenes.droplet import droplet_positions
from mps.simulation import Simulation
from mps.wall import flat_wall

# Each child first takes Python's own SIGINT handler: a process started in the background by
# a shell without job control (a script's `cmd &`) inherits SIGINT ignored, and so would the
# child, which Ctrl-C then cannot reach at all (seen: the suite run from such a script).
API_SCRIPT = """
import os, signal, threading
signal.signal(signal.SIGINT, signal.default_int_handler)
import numpy as np
from mps.api import make_params
from mps.scenes.droplet import droplet_positions
from mps.simulation import Simulation
from mps.wall import flat_wall
p = make_params(1.0, 15.0)
sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
sim.run(0.0001, 0.0001)              # 2 steps: step loop and sampling compiled (or loaded)
                                     # before the clock starts (a compile may swallow it)
threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
try:
    sim.run(30.0, 0.005)             # 600,000 steps: far longer than 0.3 s
    print("not interrupted")
except KeyboardInterrupt:
    steps = int(sim.counters[0])
    ok = bool(np.isfinite(sim.pos[:sim.n]).all()) and sim.advance(10)
    print("interrupted", steps, steps % 100 == 2, ok, int(sim.counters[0]) == steps + 10)
"""


def test_sigint_in_a_run_is_a_clean_keyboard_interrupt_between_blocks():
    out = subprocess.run([sys.executable, "-c", API_SCRIPT], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    word, steps, at_block_end, state_ok, continues = out.stdout.split()
    assert word == "interrupted"
    assert 0 < int(steps) < 600_000
    assert at_block_end == "True" and state_ok == "True" and continues == "True"


CLI_SCRIPT = """
import os, signal, sys, threading
signal.signal(signal.SIGINT, signal.default_int_handler)
import mps.api
from mps.cli import main
threading.Timer(1.0, os.kill, (os.getpid(), signal.SIGINT)).start()
sys.exit(main(["droplet", "--l0", "1.0", "--k", "15", "--t-end", "30", "--no-progress",
               "--out", sys.argv[1], "--vtk", sys.argv[2]]))
"""


def test_mps_command_interrupted_exits_130_and_writes_nothing(tmp_path):
    """Nor frames: the run's VTK frames are staged and dropped, an earlier series kept."""
    out_file = tmp_path / "run.nc"
    vtk = tmp_path / "vtk"
    vtk.mkdir()
    earlier = {"frame_00000.vtu": "an earlier run's frame", "series.pvd": "its series"}
    for name, text in earlier.items():
        (vtk / name).write_text(text)
    out = subprocess.run([sys.executable, "-c", CLI_SCRIPT, str(out_file), str(vtk)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 130, out.stderr[-2000:]
    assert "interrupted" in out.stderr
    assert not out_file.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["vtk"]          # no temporary file left either
    assert {p.name: p.read_text() for p in vtk.iterdir()} == earlier


def test_deferral_holds_then_delivers_and_restores_the_handler():
    # Python's own handler here, as in any interactive run (see API_SCRIPT); restored after
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _deferral_holds_then_delivers_and_restores_the_handler()
    finally:
        signal.signal(signal.SIGINT, previous)


def _deferral_holds_then_delivers_and_restores_the_handler():
    before = signal.getsignal(signal.SIGINT)
    caught = False
    try:
        with deferred_interrupts() as d:
            os.kill(os.getpid(), signal.SIGINT)    # held: nothing raised here
            held = d.requested
            with deferred_interrupts() as inner:   # re-entrant: the same deferral
                assert inner is d
    except KeyboardInterrupt:
        caught = True                              # delivered at the block's end
    assert held and caught
    assert signal.getsignal(signal.SIGINT) is before


def test_blocks_cut_at_the_call_budget_give_the_same_numbers(monkeypatch):
    # a block longer than CALL_PARTICLE_STEPS particle-steps is cut into several compiled
    # calls (where a Ctrl-C can be delivered); the numbers do not change
    p = make_params(1.0, 15.0)

    def final_state():
        sim = Simulation(p, droplet_positions(p.l0_m), flat_wall(-0.1, 25.0))
        calls = []
        advance = sim.advance
        sim.advance = lambda n: calls.append(n) or advance(n)
        times, rows, _ = sim.run(0.02, 0.02)       # one sample block of 400 steps
        stepping = [c for c in calls if c]             # not the 0-step load (ready_step_loop)
        return sim.pos[:sim.n].copy(), sim.vel[:sim.n].copy(), rows, stepping

    pos_a, vel_a, rows_a, calls_a = final_state()
    monkeypatch.setattr(simulation, "CALL_PARTICLE_STEPS", 18 * 50)   # 50 steps a call
    pos_b, vel_b, rows_b, calls_b = final_state()
    assert calls_a == [400] and len(calls_b) == 8 and sum(calls_b) == 400
    assert np.array_equal(pos_a, pos_b) and np.array_equal(vel_a, vel_b)
    assert np.array_equal(rows_a, rows_b)
