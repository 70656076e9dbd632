# Beyond the paper: the terminal velocity against the time step, from several starts, with
# the Poisson relaxation per step (the paper's scheme) and scaled below a reference step
# (mps/study/dt_convergence.py, README "Time step"). Target: dt_convergence (not in the
# default target). Helpers in common_dt_convergence.smk.

rule dt_convergence_run:
    """One droplet of the time-step study: l0, its k, dt, relaxation, start."""
    input:
        warmup=ancient(WARMUP),
    output:
        dtc_file("{l0}", "{k}", "{dt}", "{relax}", "{seed}"),
    log:
        log_file("dt_convergence_run", "dt_convergence", l0="{l0}", k="{k}", dt="{dt}",
                 relax="{relax}", seed="{seed}"),
    benchmark:
        bench_file("dt_convergence_run", "dt_convergence", l0="{l0}", k="{k}", dt="{dt}",
                   relax="{relax}", seed="{seed}")
    params:
        settings=DT_CONVERGENCE_SETTINGS,
    threads: 1
    resources:
        # minutes: 2 s / dt steps of 18 / l0^2 particles at about 1.5 us a particle-step, 4x
        runtime=lambda w, attempt: attempt * max(5, math.ceil(4e-6 / (float(w.dt) * float(w.l0) ** 2))),
        mem_mb=1000,
    group:
        "droplet_runs"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/dt_convergence_run.py"


rule table_dt_convergence:
    input:
        dtc_inputs,
    output:
        **table_outputs("dt_convergence"),
    log:
        f"{LOGS}/tables/dt_convergence.log",
    params:
        settings=CONFIG_SETTINGS,
        table="dt_convergence",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/tables.py"


rule dt_convergence:
    """Target: the time-step table and figure."""
    input:
        table_outputs("dt_convergence").values(),
        registry_figures("dt_convergence"),
