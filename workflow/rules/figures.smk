# Figures: PNG (in the report, with a caption) and PDF, made only from the
# tables. One rule for every figure: mps.figures.FIGURES (FIGURE_REGISTRY) says which tables each
# reads and where it goes in the report; its caption is workflow/report/<name>.rst.


rule figure:
    input:
        unpack(figure_inputs),
    output:
        png=report(
            figure("{name}"),
            caption="../report/figure.rst",
            category=lambda wildcards: FIGURE_REGISTRY[wildcards.name].category,
            subcategory=lambda wildcards: FIGURE_REGISTRY[wildcards.name].subcategory,
        ),
        pdf=figure("{name}", "pdf"),
    log:
        f"{LOGS}/figures/{{name}}.log",
    wildcard_constraints:
        name="|".join(FIGURE_REGISTRY),
    params:
        settings=CONFIG_SETTINGS,
        caption=figure_caption,
    conda:
        "../envs/mps.yaml"
    script:
        "../scripts/figure.py"
