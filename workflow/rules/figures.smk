# Figures: PNG (in the report, with a caption) and PDF, made only from the tables.


rule fig3:
    input:
        optimal_k=table("optimal_k"),
        mode_fits=table("mode_fits"),
    output:
        png=report(
            figure("fig3"),
            caption="../report/fig3.rst",
            category="Droplet",
            subcategory="optimal k",
        ),
        pdf=figure("fig3", "pdf"),
    log:
        f"{LOGS}/figures/fig3.log",
    params:
        figure="fig3",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"


rule fig5:
    input:
        optimal_k=table("optimal_k"),
        mode_fits=table("mode_fits"),
    output:
        png=report(
            figure("fig5"),
            caption="../report/fig5.rst",
            category="Droplet",
            subcategory="optimal k",
        ),
        pdf=figure("fig5", "pdf"),
    log:
        f"{LOGS}/figures/fig5.log",
    params:
        figure="fig5",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"


rule fig_search:
    input:
        optimal_k=table("optimal_k"),
        optimal_k_runs=table("optimal_k_runs"),
    output:
        png=report(
            figure("fig_search"),
            caption="../report/fig_search.rst",
            category="Droplet",
            subcategory="optimal k",
        ),
        pdf=figure("fig_search", "pdf"),
    log:
        f"{LOGS}/figures/fig_search.log",
    params:
        figure="fig_search",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"


rule fig_angle_k:
    input:
        angle_k=table("angle_k"),
    output:
        png=report(
            figure("fig_angle_k"),
            caption="../report/fig_angle_k.rst",
            category="Droplet",
            subcategory="angle x k",
        ),
        pdf=figure("fig_angle_k", "pdf"),
    log:
        f"{LOGS}/figures/fig_angle_k.log",
    params:
        figure="fig_angle_k",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"


rule fig4:
    input:
        shapes=table("shapes"),
    output:
        png=report(
            figure("fig4"),
            caption="../report/fig4.rst",
            category="Droplet",
            subcategory="shapes",
        ),
        pdf=figure("fig4", "pdf"),
    log:
        f"{LOGS}/figures/fig4.log",
    params:
        figure="fig4",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"


rule fig7:
    input:
        flow_stats=table("flow_stats"),
    output:
        png=report(
            figure("fig7"),
            caption="../report/fig7.rst",
            category="Flow",
            subcategory="flow",
        ),
        pdf=figure("fig7", "pdf"),
    log:
        f"{LOGS}/figures/fig7.log",
    params:
        figure="fig7",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"


rule fig8:
    input:
        flow_stats=table("flow_stats"),
    output:
        png=report(
            figure("fig8"),
            caption="../report/fig8.rst",
            category="Flow",
            subcategory="flow",
        ),
        pdf=figure("fig8", "pdf"),
    log:
        f"{LOGS}/figures/fig8.log",
    params:
        figure="fig8",
    group:
        "summary"
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figures.py"
