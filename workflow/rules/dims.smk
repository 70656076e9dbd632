# The 3D study beside the 2D one (config/config3d.yaml sets compare_2d_dir):
# both studies' optimal_k and mode_fits tables in one, nothing re-run.


rule table_dims_compare:
    """k_opt, its modes and eq. 18 in 2D (compare_2d_dir's tables) beside 3D (this study's)."""
    input:
        unpack(dims_compare_inputs),
    output:
        **table_outputs("dims_compare"),
    log:
        f"{LOGS}/tables/dims_compare.log",
    params:
        settings=CONFIG_SETTINGS,
        table="dims_compare",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"
