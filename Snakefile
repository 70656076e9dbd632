# The MPS droplet / flow study (SPEC 3): sweeps -> small per-run files ->
# netCDF tables (CSV copies) -> fits -> figures.
#
#   snakemake                                   # the paper's study, 2 cores (workflow/profiles/default)
#   snakemake --configfile config/quick.yaml    # a few minutes, every rule
#   snakemake --workflow-profile workflow/profiles/slurm
#   snakemake --report report.html
from snakemake.utils import min_version

min_version("8.0")


configfile: "config/config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/droplet.smk"
include: "workflow/rules/flow.smk"
include: "workflow/rules/tables.smk"
include: "workflow/rules/figures.smk"


rule all:
    input:
        all_targets(),
    default_target: True
