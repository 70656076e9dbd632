"""Table flow_ejections: per case, the ejected particles, kicked or splashed (mps.ejections)."""
import logging

from mps import ejections as EJ
from mps import study
from mps.process import freeze_long_lived, quiet_interrupt
from mps.study.archive import write_table
from mps.variables import keep_config

freeze_long_lived()  # a job process: the collector leaves what lives to the exit alone
quiet_interrupt("flow_ejections_table.py")  # Ctrl-C: one line and exit 130, no traceback

log = logging.getLogger("mps.workflow")
sm = snakemake  # noqa: F821

with study.log_to(sm.log[0]):
    table = EJ.case_table(study.load_all(sm.input))
    table.attrs["config_flow_reference_ejections"] = str(sm.config["flow_reference"].get("ejections"))
    keep_config(table, sm.config)                                                # dt_s, numerics, ...
    write_table(table, sm.output.nc, ("case",), declared_csvs=[sm.output.csv])
    log.info("%s", table.to_dataframe())
