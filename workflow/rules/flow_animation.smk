# Beyond the paper: pictures of the flow. One flow run per flow_animation case
# with every particle's position and velocity kept every frame_dt_s (the run
# file is the flow run's usual output plus the frames, mps.frames), and one GIF
# per run rendered from it (workflow/scripts/flow_animation.py). Target:
# flow_animation (also in flow_reference_all); not in the default target: the
# reference case (l0 = 0.2 mm, 2 s) takes about 10 min on one core.
# Helpers in common_flow_animation.smk.


rule flow_frames_run:
    """One flow run with the particles' positions and velocities kept every frame_dt_s."""
    input:
        warmup=ancient(WARMUP),
    output:
        run_file("flow_frames", l0="{l0}", k="{k}", q="{q}", seed="{seed}"),
    log:
        log_file("flow_frames_run", "flow_frames", l0="{l0}", k="{k}", q="{q}", seed="{seed}"),
    benchmark:
        bench_file("flow_frames_run", "flow_frames", l0="{l0}", k="{k}", q="{q}", seed="{seed}")
    params:
        settings=FLOW_SETTINGS,
        inlet=ANIM["inlet"],
        t_end_s=ANIM["t_end_s"],
        line_mm=ANIM["line_mm"],
        angle_deg=ANIM["angle_deg"],
        frame_interval_s=ANIM["frame_dt_s"],
    threads: 1
    resources:
        runtime=runtime_flow_study,
        mem_mb=3000,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_frames_run.py"


rule flow_animation_gif:
    """A GIF of one run's frames: particles coloured by x-velocity."""
    input:
        frames=animation_frames,
    output:
        gif=report(f"{FIGURES}/flow_animation_l0_{{l0}}mm.gif", caption="../report/flow_animation.rst",
                   category="Flow", subcategory="pictures of the flow"),
        meta=f"{FIGURES}/flow_animation_l0_{{l0}}mm.gif.json",
    log:
        f"{LOGS}/figures/flow_animation_l0_{{l0}}mm.log",
    params:
        settings=CONFIG_SETTINGS,
        windows_mm=ANIM["windows_mm"],
        vmax_m_s=ANIM["vmax_m_s"],
        fps=ANIM["fps"],
        dpi=ANIM["dpi"],
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_animation.py"


rule flow_animation:
    """Target: GIFs of one reference flow and one coarse flow at the same inflow, coloured by velocity."""
    input:
        [animation_gif(case["l0_mm"]) for case in ANIM["cases"]],
