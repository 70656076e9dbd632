# Helpers of workflow/rules/flow_animation.smk: the animation cases' k, their
# frames run files and GIFs.
ANIM = config["flow_animation"]


def animation_k(l0):
    """The k of the animation case at l0 (a path string): its own, else the reference's."""
    for case in ANIM["cases"]:
        if study.l0_str(case["l0_mm"]) == l0:
            return study.k_str(reference_flow_k() if case["k"] is None else case["k"])
    raise ValueError(f"flow_animation: no case with l0_mm = {l0}")


def animation_frames(wildcards):
    require_2d("flow_animation")
    check_flows("flow_animation")
    return run_file("flow_frames", l0=wildcards.l0, k=animation_k(wildcards.l0),
                    q=study.inflow_str(ANIM["inflow_mm2_s"]), seed=ANIM["seed"])


def animation_gif(l0):
    return f"{FIGURES}/flow_animation_l0_{study.l0_str(l0)}mm.gif"
