# Aggregation: the per-run files into netCDF tables (CF-style units and
# long_name from mps.variables, provenance and the config in the attributes)
# with plain CSV copies (line 1 the header; units and provenance in
# <name>.csv.json). Fits and figures read these tables only.


rule table_angle_k:
    input:
        expand(angle_k_file("{angle}", "{k}"), angle=ANGLES, k=ANGLE_KS),
    output:
        **table_outputs("angle_k"),
    log:
        f"{LOGS}/tables/angle_k.log",
    params:
        settings=CONFIG_SETTINGS,
        table="angle_k",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_optimal_k:
    input:
        expand(search_file("{l0}"), l0=OPT_L0),
    output:
        **table_outputs("optimal_k"),
        **{f"runs_{k}": v for k, v in table_outputs("optimal_k_runs").items()},
    log:
        f"{LOGS}/tables/optimal_k.log",
    params:
        settings=CONFIG_SETTINGS,
        table="optimal_k",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_mode_fits:
    """Least squares of log k against log l0 for Mode F and Mode C, the
    data-driven split and the eq. 18 theory coefficient, from optimal_k.nc."""
    input:
        table("optimal_k"),
    output:
        **table_outputs("mode_fits"),
    log:
        f"{LOGS}/tables/mode_fits.log",
    params:
        settings=CONFIG_SETTINGS,
        table="mode_fits",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_reference:
    input:
        run_file("reference"),
    output:
        **table_outputs("reference"),
    log:
        f"{LOGS}/tables/reference.log",
    params:
        settings=CONFIG_SETTINGS,
        table="reference",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_shapes:
    input:
        [run_file("shape", l0=l0) for l0 in SHAPE_L0],
    output:
        **table_outputs("shapes"),
    log:
        f"{LOGS}/tables/shapes.log",
    params:
        settings=CONFIG_SETTINGS,
        table="shapes",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_flow:
    input:
        [flow_file(l0, q, seed) for l0, q, seed in FLOW_RUNS],
    output:
        **table_outputs("flow_stats"),
    log:
        f"{LOGS}/tables/flow_stats.log",
    params:
        settings=CONFIG_SETTINGS,
        table="flow_stats",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"
