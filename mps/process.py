"""A process that runs one job and ends (a Snakemake job's script, the `mps` command):
keep Python's cyclic garbage collector off the objects that live until the exit.

Importing numba, xarray and pandas and loading the compiled step from Numba's cache leaves
a few hundred thousand objects that live as long as the process. Each full collection
walks all of them again, and the interpreter's exit walks them once more: measured on a
2 s flow at l0 = 4.254 mm (one job of the study, 1.9 s in all), 0.45 s of the process
went to those walks (README "Wall time of the study"). gc.freeze() moves the objects alive
at the call into a generation the collector never visits; garbage made later is collected
as before. Nothing a simulation computes depends on it. Not for a library session: frozen
objects are never freed, so only the processes that end with their job call this.
"""

import atexit
import gc


def freeze_long_lived():
    """Hide every object alive now from the collector, and again at the interpreter's exit
    (atexit runs before the exit's collections)."""
    gc.freeze()
    atexit.register(gc.freeze)


# a job stopped by Ctrl-C exits as the `mps` command does (mps.cli.main): 128 + SIGINT
INTERRUPTED_EXIT = 130


def quiet_interrupt(name):
    """A Ctrl-C that reaches the top of a job's script ends it with one line and exit code
    130, not a traceback: a terminal's Ctrl-C goes to every job of a Snakemake run, and each
    had printed its KeyboardInterrupt's frames. Outputs are whole or absent either way
    (provenance.write_netcdf writes a temporary file and renames it)."""
    import os
    import sys
    previous = sys.excepthook

    def hook(kind, value, tb):
        if not issubclass(kind, KeyboardInterrupt):
            return previous(kind, value, tb)
        sys.stderr.write(f"{name}: interrupted; no output written for the unfinished job\n")
        sys.stderr.flush()
        os._exit(INTERRUPTED_EXIT)   # past the interpreter's own exit, which would print again
    sys.excepthook = hook
