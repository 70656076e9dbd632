"""mps: a compact Numba MPS solver for droplets and water flow on walls.

Re-runs Kushiya, Koshizuka, Koyama & Nakajima, "Simulation of droplet sliding
and water flow on wall surface using roughness parameter in particle method".
"""

from ._jit_cache import ensure_fresh_cache
from ._version import __version__

# Numba's cache does not see a change in a called function's module: drop the cache when
# any source changed (mps/_jit_cache.py), before a compiled module is imported.
ensure_fresh_cache()

__all__ = ["constants", "run_droplet", "run_flow", "__version__"]


def __getattr__(name):
    # mps.run_droplet etc. import mps.api (numba, xarray: ~1 s) at first use, so that
    # `import mps.study.cases` (the Snakefile, once per Snakemake process) stays light
    if name in ("constants", "run_droplet", "run_flow"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
