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
        f"{RUNS}/angle_k/l0_mm={ANGLE_K_L0}/angle_deg={{angle}}/k={{k}}.nc",
    log:
        f"{LOGS}/angle_k_run/angle_deg={{angle}}_k={{k}}.log",
    benchmark:
        f"{BENCH}/angle_k_run/angle_deg={{angle}}_k={{k}}.tsv"
    params:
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
    runs/optimal_k/l0_mm=.../runs/ and reused when the search is repeated."""
    input:
        ancient(WARMUP),
    output:
        search_file("{l0}"),
    log:
        f"{LOGS}/optimal_k_search/l0_mm={{l0}}.log",
    benchmark:
        f"{BENCH}/optimal_k_search/l0_mm={{l0}}.tsv"
    params:
        cache_dir=lambda wildcards: f"{RUNS}/optimal_k/l0_mm={wildcards.l0}/runs",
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
        f"{RUNS}/reference/reference.nc",
    log:
        f"{LOGS}/reference.log",
    benchmark:
        f"{BENCH}/reference.tsv"
    params:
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
        f"{RUNS}/shapes/l0_mm={{l0}}.nc",
    log:
        f"{LOGS}/shape/l0_mm={{l0}}.log",
    benchmark:
        f"{BENCH}/shape/l0_mm={{l0}}.tsv"
    params:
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
