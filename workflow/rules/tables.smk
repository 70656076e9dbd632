# Aggregation: the per-run files into netCDF tables (CF-style units and
# long_name, provenance and the config in the attributes) with CSV copies.
# Fits and figures read these tables only.


rule table_angle_k:
    input:
        expand(angle_k_file("{angle}", "{k}"), angle=ANGLES, k=ANGLE_KS),
    output:
        nc=table("angle_k"),
        csv=table("angle_k", "csv"),
    log:
        f"{LOGS}/tables/angle_k.log",
    params:
        table="angle_k",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_optimal_k:
    input:
        expand(search_file("{l0}"), l0=OPT_L0),
    output:
        nc=table("optimal_k"),
        csv=table("optimal_k", "csv"),
        runs_nc=table("optimal_k_runs"),
        runs_csv=table("optimal_k_runs", "csv"),
    log:
        f"{LOGS}/tables/optimal_k.log",
    params:
        table="optimal_k",
    group:
        "summary"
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
        nc=table("mode_fits"),
        csv=table("mode_fits", "csv"),
        split_csv=table("mode_fits_split", "csv"),
    log:
        f"{LOGS}/tables/mode_fits.log",
    params:
        table="mode_fits",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_reference:
    input:
        f"{RUNS}/reference/reference.nc",
    output:
        nc=table("reference"),
        csv=table("reference", "csv"),
    log:
        f"{LOGS}/tables/reference.log",
    params:
        table="reference",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_shapes:
    input:
        expand(f"{RUNS}/shapes/l0_mm={{l0}}.nc", l0=SHAPE_L0),
    output:
        nc=table("shapes"),
        csv=table("shapes", "csv"),
    log:
        f"{LOGS}/tables/shapes.log",
    params:
        table="shapes",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule table_flow:
    input:
        [flow_file(l0, q, seed) for l0, q, seed in FLOW_RUNS],
    output:
        nc=table("flow_stats"),
        csv=table("flow_stats", "csv"),
        seed_csv=table("flow_stats_seed", "csv"),
    log:
        f"{LOGS}/tables/flow_stats.log",
    params:
        table="flow_stats",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"
