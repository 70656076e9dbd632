# Beyond the paper: a droplet-size-aware k (docs/design.md "A size-aware k"). The
# reference velocity u_ref(D) of each droplet size at the reference resolution, the
# calibration map k_opt(l0, D), held-out sizes with the size-aware k and with the
# constant k, and the water flow with the size-aware k against the reference flow.
# Target: size_k (not in the default target: README "A size-aware k" gives its cost).
# Helpers in common_size_k.smk.


rule size_reference_run:
    """One start of the reference droplet of diameter d (seed 0 exact, others perturbed),
    at the reference k (reference.k, else the optimal k of the finished optimal_k table)."""
    input:
        warmup=ancient(WARMUP),
    output:
        run_file("size_reference", d="{d}", seed="{seed}"),
    log:
        log_file("size_reference_run", "size_reference", d="{d}", seed="{seed}"),
    benchmark:
        bench_file("size_reference_run", "size_reference", d="{d}", seed="{seed}")
    params:
        settings=SIZE_REFERENCE_SETTINGS,
        kind="size_reference",
        k=lambda w: size_reference_k(),
    threads: 1
    resources:
        runtime=runtime_size_droplet,
        mem_mb=1500,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_run.py"


rule size_k_search:
    """The k at spacing l0 with which a droplet of diameter d slides at u_ref(d)."""
    input:
        warmup=ancient(WARMUP),
        reference=lambda w: size_reference_files(w.d),
    output:
        run_file("size_search", d="{d}", l0="{l0}"),
    log:
        log_file("size_k_search", "size_search", d="{d}", l0="{l0}"),
    benchmark:
        bench_file("size_k_search", "size_search", d="{d}", l0="{l0}")
    params:
        settings=SIZE_SEARCH_SETTINGS,
        kind="search",
        cache_dir=lambda w: run_file("size_search_cache", d=w.d, l0=w.l0),
    priority: 5
    threads: 1
    resources:
        runtime=lambda w, attempt: 10 * runtime_size_droplet(w, attempt),
        mem_mb=1500,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_run.py"


rule table_size_k:
    """u_ref(D) and the calibration map k_opt(l0, D)."""
    input:
        reference=[f for d in SIZE_D + SIZE_CURVE + SIZE_HELD for f in size_reference_files(d)],
        searches=size_map_inputs,
    output:
        **with_sidecars(
            reference=table("size_reference"),
            reference_csv=table("size_reference", "csv"),
            reference_seed_csv=table("size_reference_seed", "csv"),
            k_map=table("k_map"),
            k_map_csv=table("k_map", "csv"),
            k_map_curve_csv=table("k_map_curve_diameter_mm", "csv"),
        ),
    log:
        f"{LOGS}/tables/size_k.log",
    params:
        settings=CONFIG_SETTINGS,
        table="k_map",
        k_ref=lambda w: size_reference_k(),
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_tables.py"


rule size_check_run:
    """One start of a held-out droplet size at spacing l0 (seed 0 exact, others perturbed),
    with the size-aware k (the map) or with the constant k of l0 (the 4.8 mm droplet's
    optimal k from the finished optimal_k table)."""
    input:
        warmup=ancient(WARMUP),
        k_map=table("k_map"),
    output:
        run_file("size_check", model="{model}", d="{d}", l0="{l0}", seed="{seed}"),
    log:
        log_file("size_check_run", "size_check", model="{model}", d="{d}", l0="{l0}", seed="{seed}"),
    benchmark:
        bench_file("size_check_run", "size_check", model="{model}", d="{d}", l0="{l0}", seed="{seed}")
    params:
        settings=SIZE_CHECK_SETTINGS,
        kind="check",
        k=lambda w: archived_k(w.l0, "size_k (the constant k of each l0)") if w.model == "constant" else None,
    threads: 1
    resources:
        runtime=runtime_size_droplet,
        mem_mb=1500,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_run.py"


rule size_flow_run:
    """One seed of a flow case with the size-aware k."""
    input:
        warmup=ancient(WARMUP),
        k_map=table("k_map"),
    output:
        run_file("size_flow", l0="{l0}", q="{q}", seed="{seed}"),
    log:
        log_file("size_flow_run", "size_flow", l0="{l0}", q="{q}", seed="{seed}"),
    benchmark:
        bench_file("size_flow_run", "size_flow", l0="{l0}", q="{q}", seed="{seed}")
    params:
        settings=SIZE_FLOW_SETTINGS,
        kind="flow",
    threads: 1
    resources:
        runtime=lambda w, attempt: runtime_flow_study(w, attempt),
        mem_mb=2000,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_run.py"


rule table_size_check:
    """Held-out sizes at every l0, with both k models, against their u_ref(D)."""
    input:
        reference=table("size_reference"),
        checks=size_check_files(),
    output:
        **with_sidecars(
            check=table("size_check"),
            check_csv=table("size_check", "csv"),
            check_seed_csv=table("size_check_seed", "csv"),
        ),
    log:
        f"{LOGS}/tables/size_check.log",
    params:
        settings=CONFIG_SETTINGS,
        table="size_check",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_tables.py"


rule table_flow_size_k:
    """The flow with the size-aware k, and the constant-k cases, against the reference flow."""
    input:
        flows=lambda w: size_flow_files(),
        reference_flow=lambda w: reference_runs(),
        coarse=lambda w: coarse_runs(),
    output:
        **with_sidecars(
            flow=table("flow_size_k"),
            flow_csv=table("flow_size_k", "csv"),
        ),
    log:
        f"{LOGS}/tables/flow_size_k.log",
    params:
        settings=CONFIG_SETTINGS,
        table="flow_size_k",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_tables.py"


rule fig_size_k:
    input:
        reference=table("size_reference"),
        k_map=table("k_map"),
        check=table("size_check"),
        flow=table("flow_size_k"),
    output:
        u_ref=report(figure("fig_size_reference"), caption="../report/fig_size_reference.rst",
                     category="Droplet", subcategory="size-aware k"),
        u_ref_pdf=figure("fig_size_reference", "pdf"),
        k_map=report(figure("fig_k_map"), caption="../report/fig_k_map.rst",
                     category="Droplet", subcategory="size-aware k"),
        k_map_pdf=figure("fig_k_map", "pdf"),
        check=report(figure("fig_size_check"), caption="../report/fig_size_check.rst",
                     category="Droplet", subcategory="size-aware k"),
        check_pdf=figure("fig_size_check", "pdf"),
    log:
        f"{LOGS}/figures/fig_size_k.log",
    params:
        settings=CONFIG_SETTINGS,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/size_k_figures.py"


rule size_k:
    """Target: u_ref(D), the calibration map k_opt(l0, D), the held-out sizes and the flow with the size-aware k."""
    input:
        table("size_reference"),
        table("k_map"),
        table("size_check"),
        table("flow_size_k"),
        figure("fig_size_reference"),
        figure("fig_k_map"),
        figure("fig_size_check"),
