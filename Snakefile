# The MPS droplet / flow study of Kushiya, Koshizuka, Koyama & Nakajima, "Simulation of
# droplet sliding and water flow on wall surface using roughness parameter in particle
# method" (docs/design.md §3): sweeps -> small per-run files ->
# netCDF tables (CSV copies) -> fits -> figures.
#
#   snakemake --workflow-profile workflow/profiles/default      # the paper's study, 2 cores
#   snakemake --workflow-profile workflow/profiles/default --configfile config/quick.yaml
#   snakemake --workflow-profile workflow/profiles/slurm        # a SLURM cluster
# (Snakemake looks for a default workflow profile only in profiles/ beside this
# file, so name workflow/profiles/default explicitly.) Outputs go below
# results_dir: --config results_dir=/some/where.
#   snakemake --workflow-profile workflow/profiles/default speed_error   # speed vs error
#   snakemake --report report.html
from pathlib import Path

from snakemake.utils import min_version

min_version("8.0")


# the paper's study; a --configfile (e.g. config/quick.yaml) is merged over it,
# from whichever directory Snakemake runs in (--directory)
configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/common_flow_reference.smk"
include: "workflow/rules/common_size_k.smk"
include: "workflow/rules/common_flow_animation.smk"
include: "workflow/rules/common_dt_convergence.smk"
include: "workflow/rules/droplet.smk"
include: "workflow/rules/flow.smk"
include: "workflow/rules/tables.smk"
include: "workflow/rules/figures.smk"
include: "workflow/rules/speed_error.smk"
include: "workflow/rules/dt_convergence.smk"
include: "workflow/rules/flow_animation.smk"
include: "workflow/rules/flow_reference.smk"
include: "workflow/rules/size_k.smk"
include: "workflow/rules/dims.smk"


# Tables and figures: seconds of work each, in the main Snakemake process (on a
# cluster, the submitting host) rather than as SLURM jobs. Through SLURM each job
# of theirs paid a Snakemake start-up (imports, parse, DAG: 4-9 s) inside the
# allocation, one after another (the jobstep runs a group's members one at a
# time), plus the queue: the quick study's summary group of 16 was its longest
# job. Here they run a few at a time, seconds in all.
localrules:
    all,
    table_angle_k,
    table_optimal_k,
    table_mode_fits,
    table_reference,
    table_shapes,
    table_flow,
    table_drift,
    table_speed_error,
    figure,
    table_reference_flow,
    table_flow_regime,
    table_flow_inlets,
    fig_flow_reference,
    table_flow_ejections,
    table_dt_convergence,
    table_size_k,
    table_size_check,
    table_flow_size_k,
    fig_size_k,
    flow_animation_gif,
    table_dims_compare,


rule all:
    """Target (default): the paper's study: angle x k, the optimal-k search, Mode F / C fits, Table 3's flows, Figs. 3-8 and their tables."""
    input:
        all_targets(),
    default_target: True
