"""Ctrl-C during a run: held until the compiled call it lands in has returned.

Python runs a signal's handler at the next bytecode it executes. While a compiled step loop
runs, that is inside Numba's boxing of the loop's result (it fetches the Lists namedtuple's
class through a Python call), and a KeyboardInterrupt raised there leaves Numba a NULL
object: the process died with a segmentation fault (`timeout -s INT 4 mps droplet --l0 0.5
--k 17 --t-end 5`, rc 139; the known hazard of interrupting Numba code, numba/numba#2324).
Inside `deferred_interrupts()` SIGINT only notes the request; `deliver()` then hands it to
the handler that was there before (Python's default raises KeyboardInterrupt) at a point
of our choosing, between two compiled calls, and the state is whole. The run loop
(Simulation.run) delivers after every block; a block is at most CALL_PARTICLE_STEPS
particle-steps, so the wait is seconds at most.
"""

import signal
import threading
from contextlib import contextmanager

# particle-steps of one compiled call of the run loop at most: about 2-5 s of one core
CALL_PARTICLE_STEPS = 5_000_000


class _Deferral:
    def __init__(self, previous):
        self.previous = previous
        self.requested = False

    def note(self, signum, frame):
        self.requested = True

    def deliver(self):
        """Run the held handler now (the default one raises KeyboardInterrupt)."""
        if self.requested:
            self.requested = False
            self.previous(signal.SIGINT, None)


_active = None


@contextmanager
def deferred_interrupts():
    """Hold SIGINT for the block; yields an object whose deliver() hands a held interrupt
    on. Does nothing outside the main thread or when SIGINT is ignored or not Python's
    (SIG_IGN, SIG_DFL): then nothing is held, and deliver() does nothing. Re-entrant: an
    inner block shares the outer one's deferral."""
    global _active
    if _active is not None:
        yield _active
        return
    if threading.current_thread() is not threading.main_thread():
        yield _Deferral(None)
        return
    previous = signal.getsignal(signal.SIGINT)
    if not callable(previous):
        yield _Deferral(None)
        return
    deferral = _Deferral(previous)
    signal.signal(signal.SIGINT, deferral.note)
    _active = deferral
    try:
        yield deferral
    finally:
        _active = None
        signal.signal(signal.SIGINT, previous)
    deferral.deliver()  # one that came in the block's last call
