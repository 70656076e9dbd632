# Speed against error (issue: speed/accuracy): droplets at every l0 with its
# optimal k (and, for Mode C, the eq. 18 k), a spacing finer than the paper's
# with the reference k, the time-step study, and the flow cases' wall times.
#   snakemake --profile workflow/profiles/default speed_error
rule speed_error_run:
    """One droplet of the speed-vs-error study (k from the search tables)."""
    input:
        warmup=ancient(WARMUP),
        search=se_search_input,
    output:
        se_file("{l0}", "{kind}", "{dt}"),
    log:
        log_file("speed_error_run", "speed_error", l0="{l0}", kind="{kind}", dt="{dt}"),
    benchmark:
        bench_file("speed_error_run", "speed_error", l0="{l0}", kind="{kind}", dt="{dt}")
    params:
        settings=SPEED_ERROR_SETTINGS,
    threads: 1
    resources:
        runtime=runtime_droplet,
        mem_mb=1000,
    group:
        "droplet_runs"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/speed_error_run.py"


rule table_speed_error:
    input:
        droplets=[se_file(l0, kind, se_dt(l0, kind)) for l0, kind in SE_DROPLETS],
        dt=[se_file(l0, "opt", dt) for l0, dt in SE_DT],
        flow_stats=table("flow_stats") if HAS_FLOW else [],
        flow_runs=[flow_file(l0, q, s) for l0, q, s in FLOW_RUNS],
    output:
        **table_outputs("speed_error"),
    log:
        f"{LOGS}/tables/speed_error.log",
    params:
        settings=CONFIG_SETTINGS,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/speed_error_table.py"


rule speed_error:
    """Target: the speed-vs-error table and figure."""
    input:
        table_outputs("speed_error").values(),
        figure("fig_speed_error"),
        figure("fig_speed_error", "pdf"),


rule table_drift:
    """vx(t) per l0 at its optimal k (the speed_error 'opt' runs): is it terminal?"""
    input:
        [se_file(l0, "opt", se_dt(l0, "opt")) for l0 in OPT_L0],
    output:
        **table_outputs("drift"),
    log:
        f"{LOGS}/tables/drift.log",
    params:
        settings=CONFIG_SETTINGS,
        table="drift",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"
