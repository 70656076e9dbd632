"""mps: a compact Numba MPS solver for droplets and water flow on walls.

Re-runs Kushiya, Koshizuka, Koyama & Nakajima, "Simulation of droplet sliding
and water flow on wall surface using roughness parameter in particle method".
"""

from ._version import __version__
from .api import constants, run_droplet, run_flow  # noqa: F401

__all__ = ["constants", "run_droplet", "run_flow", "__version__"]
