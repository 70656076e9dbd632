"""Table flow_ejections: per case, the ejected particles, kicked or splashed (mps.ejections)."""
import json
import logging

from mps import ejections as EJ
from mps import study
from mps.process import freeze_long_lived
from mps.study.archive import write_table

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821

with study.log_to(sm.log[0]):
    table = EJ.case_table(study.load_all(sm.input))
    table.attrs["config_flow_reference_ejections"] = str(sm.config["flow_reference"].get("ejections"))
    table.attrs["config"] = json.dumps(sm.config, sort_keys=True, default=str)   # dt_s, numerics, ...
    table.attrs.setdefault("history", f"{table.attrs.get('created_utc', '')} written by mps.study")
    write_table(table, sm.output.nc, ("case",), declared_csvs=[sm.output.csv])
    log.info("%s", table.to_dataframe())
