# Droplet runs: compile once, the angle x k sweep, the optimal-k searches, the
# reference and the Fig. 4 shapes. Every run writes one small netCDF file.


rule warmup:
    """Compile (or load) the Numba solver once, before any fan-out: every
    simulation rule takes this file as an (ancient) input, so the cache in
    mps/__pycache__ is written by one process only."""
    output:
        WARMUP,
    log:
        f"{LOGS}/warmup.log",
    benchmark:
        f"{BENCH}/warmup.tsv"
    threads: 1
    resources:
        runtime=10,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/warmup.py"


rule angle_k_run:
    """One droplet of the angle x k sweep (paper 3.2): terminal velocity and the
    advancing / receding contact angles of the shape at snapshot_time_s."""
    input:
        ancient(WARMUP),
    output:
        angle_k_file("{angle}", "{k}"),
    log:
        log_file("angle_k_run", "angle_k", l0=ANGLE_K_L0, angle="{angle}", k="{k}"),
    benchmark:
        bench_file("angle_k_run", "angle_k", l0=ANGLE_K_L0, angle="{angle}", k="{k}")
    params:
        settings=angle_k_run_settings,
        kind="angle_k",
    threads: 1
    resources:
        runtime=runtime_droplet,
        mem_mb=1000,
    group:
        "droplet_runs"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/droplet_run.py"


rule optimal_k_search:
    """The optimal k of one l0 (Table 2): a log-spaced sweep bracketing the
    target velocity, log-log refinement, and perturbed repeats where the
    velocity is not monotonic in k. One job per l0 (the search is sequential:
    each round depends on the last); each of its runs is also kept in
    its search_cache folder and reused when the search is repeated."""
    input:
        ancient(WARMUP),
    output:
        search_file("{l0}"),
    log:
        log_file("optimal_k_search", "search", l0="{l0}"),
    benchmark:
        bench_file("optimal_k_search", "search", l0="{l0}")
    params:
        settings=search_run_settings,
        cache_dir=lambda wildcards: run_file("search_cache", l0=wildcards.l0),
    # first in the queue: the searches are sequential chains (the l0 = 0.2 mm one,
    # an ensemble of 2 s runs, is the study's longest job) and the speed-error runs,
    # the reference and the drift figure wait for them
    priority: 10
    threads: 1
    resources:
        runtime=runtime_search,
        mem_mb=1500,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/optimal_k_search.py"


rule reference:
    """The reference droplet (l0 = 0.2 mm, alpha = 50 deg) at its k (the optimal
    k of its l0 unless reference.k is given), with its shape at shapes.time_s."""
    input:
        warmup=ancient(WARMUP),
        search=reference_inputs,
    output:
        run_file("reference"),
    log:
        log_file("reference", "reference"),
    benchmark:
        bench_file("reference", "reference")
    params:
        settings=reference_run_settings,
        kind="reference",
    threads: 1
    resources:
        runtime=lambda wildcards, attempt: attempt
        * max(5, math.ceil(4 * droplet_seconds(REF["l0_mm"], config["t_end_s"]) / 60)),
        mem_mb=1000,
    group:
        "droplet_runs"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/droplet_run.py"


rule shape:
    """Fig. 4: one droplet at its optimal k, particle positions at shapes.time_s."""
    input:
        warmup=ancient(WARMUP),
        search=search_file("{l0}"),
    output:
        run_file("shape", l0="{l0}"),
    log:
        log_file("shape", "shape", l0="{l0}"),
    benchmark:
        bench_file("shape", "shape", l0="{l0}")
    params:
        settings=shape_run_settings,
        kind="shape",
    threads: 1
    resources:
        runtime=runtime_droplet,
        mem_mb=1000,
    group:
        "droplet_runs"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/droplet_run.py"
