"""A GIF of one flow run's frames (mps.animation), from the run file alone."""
import json

import xarray as xr

from mps.animation import render_gif
from mps.process import freeze_long_lived, quiet_interrupt

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_animation.py")  # Ctrl-C: one line and exit 130, no traceback

sm = snakemake  # noqa: F821
with open(sm.log[0], "w") as log, xr.open_dataset(sm.input.frames) as ds:
    meta = render_gif(ds.load(), sm.output.gif, source=sm.input.frames,
                      windows_mm=sm.params.windows_mm, vmax_m_s=float(sm.params.vmax_m_s),
                      fps=float(sm.params.fps), dpi=float(sm.params.dpi))
    print(json.dumps(meta, indent=1, default=str), file=log)
