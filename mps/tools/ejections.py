"""Command line of mps.ejections: what a flow's ejected particles are (kicked or splashed).

    python -m mps.tools.ejections --l0 0.5 --k 19 --inflow 1000 --seed 0 [--csv FILE]
"""
import sys

from ..ejections import main  # noqa: F401  (this module's main, as every tool's)

if __name__ == "__main__":
    sys.exit(main())
