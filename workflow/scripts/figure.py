"""One figure of the registry mps.figures.FIGURES, from the tables alone."""
import json
import traceback
from pathlib import Path

from mps import figures
from mps.process import freeze_long_lived, quiet_interrupt

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("figure.py")  # Ctrl-C: one line and exit 130, no traceback

sm = snakemake  # noqa: F821
name = sm.wildcards.name
tables = dict(sm.input.items())
stem = Path(sm.output.png).with_suffix("")
if Path(sm.output.pdf).with_suffix("") != stem:
    raise RuntimeError("png and pdf outputs must share a stem")
kwargs = {}
if name in ("fig7", "fig7_reference"):
    kwargs = {"inflow": float(sm.config["flow"]["fig7_inflow_mm2_s"])}
with open(sm.log[0], "w") as log:
    print(json.dumps({"figure": name, "tables": tables}), file=log)
    try:
        figures.make(name, tables, stem, **kwargs)
    except Exception:
        traceback.print_exc(file=log)   # the log Snakemake shows on failure says why
        raise
