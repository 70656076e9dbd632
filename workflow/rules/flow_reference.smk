# Beyond the paper: the water flow against a fine-resolution reference (l0 =
# 0.2 mm with the droplet study's reference k), the regime map against inflow,
# the inlet families, and what the ejected particles are. Targets: reference_flow,
# flow_regime, flow_inlets, flow_ejections (also run by `snakemake flow_reference_all`);
# not in the default target because of their cost (README: "The water flow against a
# reference").
# Helpers in common_flow_reference.smk.


rule flow_study_run:
    """One seed of one flow case of the reference / regime / inlet studies."""
    input:
        warmup=ancient(WARMUP),
    output:
        run_file("flow_study", inlet="{inlet}", l0="{l0}", k="{k}", q="{q}", seed="{seed}"),
    log:
        log_file("flow_study_run", "flow_study", inlet="{inlet}", l0="{l0}", k="{k}", q="{q}", seed="{seed}"),
    benchmark:
        bench_file("flow_study_run", "flow_study", inlet="{inlet}", l0="{l0}", k="{k}", q="{q}", seed="{seed}")
    wildcard_constraints:
        inlet="|".join(INLETS),
    params:
        settings=FLOW_SETTINGS,
        t_end_s=FREF["t_end_s"],
        line_mm=FREF["line_mm"],
        angle_deg=FREF["angle_deg"],
    threads: flow_study_threads
    resources:
        runtime=runtime_flow_study,
        mem_mb=2000,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_study_run.py"


rule table_reference_flow:
    input:
        reference=lambda w: reference_runs(),
        coarse=lambda w: coarse_runs(),
    output:
        **with_sidecars(
            reference=table("reference_flow"),
            reference_csv=table("reference_flow", "csv"),
            reference_bins_csv=table("reference_flow_velocity_bin", "csv"),
            reference_sizes_csv=table("reference_flow_size_class", "csv"),
            versus=table("flow_vs_reference"),
            versus_csv=table("flow_vs_reference", "csv"),
        ),
    log:
        f"{LOGS}/tables/reference_flow.log",
    params:
        settings=CONFIG_SETTINGS,
        table="reference_flow",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_reference_tables.py"


rule table_flow_regime:
    input:
        regime=lambda w: regime_runs(),
        reference=lambda w: reference_runs(),
    output:
        **with_sidecars(
            nc=table("flow_regime"),
            csv=table("flow_regime", "csv"),
            bins_csv=table("flow_regime_velocity_bin", "csv"),
            sizes_csv=table("flow_regime_size_class", "csv"),
            exponents=table("flow_regime_exponents"),
            exponents_csv=table("flow_regime_exponents", "csv"),
        ),
    log:
        f"{LOGS}/tables/flow_regime.log",
    params:
        settings=CONFIG_SETTINGS,
        table="flow_regime",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_reference_tables.py"


rule table_flow_inlets:
    input:
        inlets=lambda w: inlet_runs(),
    output:
        **with_sidecars(
            nc=table("flow_inlets"),
            csv=table("flow_inlets", "csv"),
            bins_csv=table("flow_inlets_velocity_bin", "csv"),
            sizes_csv=table("flow_inlets_size_class", "csv"),
            versus=table("flow_inlets_vs_reference"),
            versus_csv=table("flow_inlets_vs_reference", "csv"),
        ),
    log:
        f"{LOGS}/tables/flow_inlets.log",
    params:
        settings=CONFIG_SETTINGS,
        table="flow_inlets",
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_reference_tables.py"


rule flow_ejection_trace:
    """One seed of one flow case run step by step, each ejected particle recorded (mps.ejections)."""
    input:
        warmup=ancient(WARMUP),
    output:
        run_file("flow_ejections", l0="{l0}", k="{k}", q="{q}", seed="{seed}"),
    log:
        log_file("flow_ejection_trace", "flow_ejections", l0="{l0}", k="{k}", q="{q}", seed="{seed}"),
    benchmark:
        bench_file("flow_ejection_trace", "flow_ejections", l0="{l0}", k="{k}", q="{q}", seed="{seed}")
    params:
        settings=FLOW_SETTINGS,
        t_end_s=FREF["t_end_s"],
        line_mm=FREF["line_mm"],
        angle_deg=FREF["angle_deg"],
    threads: 1
    resources:
        runtime=lambda w, attempt: 2 * runtime_flow_study(w, attempt),
        mem_mb=2000,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_ejection_trace.py"


rule table_flow_ejections:
    input:
        lambda w: ejection_runs(),
    output:
        **with_sidecars(
            nc=table("flow_ejections"),
            csv=table("flow_ejections", "csv"),
        ),
    log:
        f"{LOGS}/tables/flow_ejections.log",
    params:
        settings=CONFIG_SETTINGS,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_ejections_table.py"


rule fig_flow_reference:
    input:
        reference=table("reference_flow"),
        versus=table("flow_vs_reference"),
        regime=table("flow_regime"),
        exponents=table("flow_regime_exponents"),
    output:
        distributions=report(figure("fig_flow_distributions"), caption="../report/fig_flow_distributions.rst",
                             category="Flow", subcategory="flow against the reference"),
        distributions_pdf=figure("fig_flow_distributions", "pdf"),
        regime=report(figure("fig_flow_regime"), caption="../report/fig_flow_regime.rst",
                      category="Flow", subcategory="flow against the reference"),
        regime_pdf=figure("fig_flow_regime", "pdf"),
    log:
        f"{LOGS}/figures/fig_flow_reference.log",
    params:
        settings=CONFIG_SETTINGS,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/flow_reference_figures.py"


rule reference_flow:
    """Target: the reference flow (l0 = 0.2 mm, 10 seeds an inflow) and every Table 3 case against it (flow_vs_reference)."""
    input:
        table("reference_flow"),
        table("flow_vs_reference"),
        figure("fig_flow_distributions"),
        # Figs. 7 and 8 with the reference (mps.figures.FIGURES: fig7_reference, fig8_reference)
        registry_figures("reference_flow"),


rule flow_regime:
    """Target: mean and spread against inflow (83.3-1000 mm^2/s) for each l0, and the u ~ Q^b fits."""
    input:
        table("flow_regime"),
        figure("fig_flow_regime"),


rule flow_inlets:
    """Target: the inlet families (column, rest, film, droplet) at the reference and at l0 = 1.0 mm."""
    input:
        table("flow_inlets"),


rule flow_ejections:
    """Target: the regime map's high-inflow runs traced step by step: what each ejected particle is."""
    input:
        table("flow_ejections"),


rule flow_reference_all:
    """Target: reference_flow, flow_regime, flow_inlets and flow_ejections, with their figures."""
    input:
        rules.reference_flow.input,
        rules.flow_regime.input,
        rules.flow_inlets.input,
        rules.flow_ejections.input,
        rules.flow_animation.input,
