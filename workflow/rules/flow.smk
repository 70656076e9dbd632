# Water flow (paper 4, Table 3): one run per case and seed, via mps.api.run_flow.


rule flow_run:
    """One seed of one flow case: every crossing of the measurement line."""
    input:
        warmup=ancient(WARMUP),
        search=flow_inputs,
    output:
        flow_file("{l0}", "{q}", "{seed}"),
    log:
        log_file("flow_run", "flow", l0="{l0}", q="{q}", seed="{seed}"),
    benchmark:
        bench_file("flow_run", "flow", l0="{l0}", q="{q}", seed="{seed}")
    params:
        settings=flow_run_settings,
    threads: 1
    resources:
        runtime=runtime_flow,
        mem_mb=1500,
    group:
        "flow_runs"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_run.py"
