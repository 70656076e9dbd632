# Helpers of workflow/rules/dt_convergence.smk (the terminal velocity against dt).

DTC = config["dt_convergence"]


def dtc_runs():
    """(l0, k, dt, relaxation, start) wildcards of every run: each case's stable dts."""
    from mps.study import dt_convergence as D
    out = []
    for case in DTC["cases"]:
        l0, k = float(case["l0_mm"]), float(case["k"])
        for dt, mode, start in D.plan(D.stable_dts(l0, DTC["dt_s"]), D.MODES, DTC["starts"],
                                      DTC["reference_dt_s"]):
            out.append((study.l0_str(l0), study.k_str(k), study.dt_str(dt), mode, str(start)))
    return out


def dtc_inputs(wildcards):
    """The time-step table's runs; a config whose every dt is past its l0's stability limits
    would make an empty table: refused, saying so."""
    runs = dtc_runs()
    if not runs:
        refuse("config: dt_convergence has no run: every dt_s of dt_convergence.dt_s is past the "
               "stability limits of its cases' l0 (mps stability), or there is no case")
    return [dtc_file(*r) for r in runs]


def dtc_file(l0, k, dt, relax, seed):
    return run_file("dt_convergence", l0=l0, k=k, dt=dt, relax=relax, seed=seed)


# what a time-step run reads beyond its file name (common.smk, "what a run reads")
# (dt_s aside: each run has its own, in its name)
DT_CONVERGENCE_SETTINGS = study.settings_key({key: v for key, v in study.run_kwargs(config).items() if key != "dt_s"},
                                             config["dt_convergence"]["perturb_l0"],
                                             config["dt_convergence"]["reference_dt_s"])
