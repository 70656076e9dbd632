# Helpers of workflow/rules/flow_reference.smk: the reference k, run-file lists
# of the reference, regime and inlet studies, their runtimes.
import functools

from mps import params as P
from mps.params import INLETS

FREF = config["flow_reference"]


@functools.cache
def check_flows(target):
    """The checks each flow run of a target beyond the paper makes before it starts
    (mps.study.flow_problems), made once when the target's jobs enter the DAG: not at the
    workflow's start, where they would refuse the default target for a section it never runs."""
    ref, reg, ins = FREF["l0_mm"], FREF["regime"], FREF["inlets"]
    ej = FREF.get("ejections", {})
    section, settings, inlets = "flow_reference", (FREF["t_end_s"], FREF["line_mm"], FREF["angle_deg"]), [FREF["inlet"]]
    if target == "reference_flow":
        runs = [("flow_reference", ref, q) for q in FREF["inflow_mm2_s"]]
        if not runs:
            refuse("config: flow_reference.inflow_mm2_s is empty: the reference flow has no case "
                   "(its tables would be empty)")
    elif target == "flow_regime":
        runs = [("flow_reference.regime", c["l0_mm"], q) for c in reg["cases"] for q in reg["inflow_mm2_s"]]
        runs += [("flow_reference.regime (reference)", ref, q) for q in reg.get("reference_inflow_mm2_s", [])]
    elif target == "flow_inlets":
        runs = [("flow_reference.inlets", c["l0_mm"], q) for c in ins["cases"] for q in ins["inflow_mm2_s"]]
        inlets = ins["families"]
    elif target == "flow_ejections":
        runs = [("flow_reference.ejections", c["l0_mm"], q) for c in ej.get("cases", [])
                for q in ej.get("inflow_mm2_s", [])]
    elif target == "size_k":
        runs = [("size_k.flow_cases", c["l0_mm"], q) for c in SIZE["flow_cases"] for q in SIZE["flow_inflow_mm2_s"]]
    elif target == "flow_animation":
        runs = [("flow_animation", c["l0_mm"], ANIM["inflow_mm2_s"]) for c in ANIM["cases"]]
        section, settings, inlets = "flow_animation", (ANIM["t_end_s"], ANIM["line_mm"], ANIM["angle_deg"]), [ANIM["inlet"]]
    problems = []
    if target == "flow_animation":
        try:
            P.check_frame_interval(ANIM["frame_dt_s"], config["dt_s"], ANIM["t_end_s"])
        except P.ParameterError as e:
            problems.append(f"flow_animation.frame_dt_s: {e}")
    for inlet in inlets:
        label = [(f"{lab} ({inlet} inlet)" if len(inlets) > 1 else lab, l0, q) for lab, l0, q in runs]
        problems += study.flow_problems(config, section, label, *settings, inlet=inlet)
    if problems:
        problems = list(dict.fromkeys(problems))    # the t_end problem once, not once an inlet
        refuse(f"config: the {target} target's flow runs would fail:\n  " + "\n  ".join(problems))
    return True


def reference_flow_k():
    """The reference k: the config's, else the optimal k at the reference l0 (archived_k).
    Called only when a flow-reference job is in the DAG (input functions), so other
    targets never need it."""
    if FREF["k"] is not None:
        return float(FREF["k"])
    return archived_k(FREF["l0_mm"], "flow_reference.k")


def flow_study_file(inlet, l0, k, q, seed):
    return run_file("flow_study", inlet=inlet, l0=study.l0_str(l0), k=study.k_str(k),
                    q=study.inflow_str(q), seed=int(seed))


def table3_reusable():
    """Table 3's runs stand in for the flow reference's coarse runs only when they ran as the
    reference's do (t_end, line, angle, the column inlet, a k of their own); otherwise the
    comparison would set a 0.5 s run at 100 mm beside a 2 s reference at 500 mm."""
    return (not FLOW["use_optimal_k"] and FREF["inlet"] == "column"
            and all(float(FLOW[key]) == float(FREF[key]) for key in ("t_end_s", "line_mm", "angle_deg")))


def _table3_runs(l0, k, q):
    """Run files of a Table 3 / hard flow case with this l0, k and Q (column inlet), if any."""
    if not table3_reusable():
        return []
    for _n, fl0, fk, fq, hard in FLOW_SPECS:
        if (study.l0_str(fl0), study.k_str(fk), study.inflow_str(fq)) == (
                study.l0_str(l0), study.k_str(k), study.inflow_str(q)) and not FLOW["use_optimal_k"]:
            return [flow_file(study.l0_str(fl0), study.inflow_str(fq), str(s))
                    for s in study.flow_seeds(config, hard)]
    return []


def reference_runs(inlet=None, inflows=None):
    require_2d("reference_flow")
    check_flows("reference_flow")
    inlet = inlet or FREF["inlet"]
    inflows = FREF["inflow_mm2_s"] if inflows is None else inflows
    return [flow_study_file(inlet, FREF["l0_mm"], reference_flow_k(), q, s)
            for q in inflows for s in range(FREF["seeds"])]


def coarse_runs():
    """Table 3's cases and the hard ones at the reference's inflows, as the flow study ran them."""
    qs = {study.inflow_str(q) for q in FREF["inflow_mm2_s"]}
    if table3_reusable():
        return [flow_file(study.l0_str(l0), study.inflow_str(q), str(s))
                for _n, l0, _k, q, hard in FLOW_SPECS if study.inflow_str(q) in qs
                for s in study.flow_seeds(config, hard)]
    # the same cases and seeds, run with the reference's settings
    return [flow_study_file(FREF["inlet"], l0, archived_k(l0, "flow.cases[].k") if k is None else k, q, s)
            for _n, l0, k, q, hard in FLOW_SPECS if study.inflow_str(q) in qs
            for s in study.flow_seeds(config, hard)]


def regime_runs():
    """The coarse cases at every regime inflow, and the reference above its own inflows
    (regime.reference_inflow_mm2_s, regime.reference_seeds)."""
    require_2d("flow_regime")
    check_flows("flow_regime")
    reg = FREF["regime"]
    out = []
    for case in reg["cases"]:
        for q in reg["inflow_mm2_s"]:
            reuse = _table3_runs(case["l0_mm"], case["k"], q)
            out += reuse or [flow_study_file(FREF["inlet"], case["l0_mm"], case["k"], q, s)
                             for s in range(reg["seeds"])]
    out += [flow_study_file(FREF["inlet"], FREF["l0_mm"], reference_flow_k(), q, s)
            for q in reg.get("reference_inflow_mm2_s", []) for s in range(reg.get("reference_seeds", 3))]
    return out


def inlet_runs():
    require_2d("flow_inlets")
    check_flows("flow_inlets")
    ins = FREF["inlets"]
    out = []
    for case in ins["cases"]:
        k = reference_flow_k() if case["k"] is None else case["k"]
        out += [flow_study_file(inlet, case["l0_mm"], k, q, s) for inlet in ins["families"]
                for q in ins["inflow_mm2_s"] for s in range(ins["seeds"])]
    return out


def ejection_runs():
    """The traced flows of flow_reference.ejections (mps.ejections): cases x inflows x seeds."""
    require_2d("flow_ejections")
    check_flows("flow_ejections")
    ej = FREF.get("ejections", {})
    return [run_file("flow_ejections", l0=study.l0_str(c["l0_mm"]), k=study.k_str(c["k"]),
                     q=study.inflow_str(q), seed=s)
            for c in ej.get("cases", []) for q in ej.get("inflow_mm2_s", [])
            for s in range(ej.get("seeds", 3))]


def flow_study_threads(wildcards):
    # large_flow_threads for a run of 3000 particles or more, else 1 (mps.study.flow_threads)
    return study.flow_threads(config, float(wildcards.l0), float(wildcards.q), FREF["t_end_s"])


def runtime_flow_study(wildcards, attempt):
    # measured: 0.2 mm, 83.3 mm^2/s, 2 s: 355 s (about 2000 particles alive); cost ~ Q / l0^2
    l0, q = float(wildcards.l0), float(wildcards.q)
    seconds = 355.0 * (q / 83.3) * (0.2 / l0) ** 2 * (FREF["t_end_s"] / 2.0) ** 2
    return attempt * max(15, math.ceil(3 * seconds / 60))


