# Helpers of workflow/rules/size_k.smk: the size-aware k's run-file lists, the
# reference k, runtimes.

SIZE = config["size_k"]
SIZE_D = [study.diameter_str(d) for d in SIZE["diameters_mm"]]
SIZE_HELD = [study.diameter_str(d) for d in SIZE["held_out_diameters_mm"]]
SIZE_CURVE = [study.diameter_str(d) for d in SIZE.get("curve_diameters_mm", [])]
SIZE_L0 = [study.l0_str(v) for v in SIZE["l0_mm"]]
SIZE_SEEDS = list(range(SIZE["reference_seeds"]))
# the held-out sizes' u_ref: their scatter is the held-out check's tolerance (README "A size-aware k")
SIZE_HELD_SEEDS = list(range(SIZE.get("held_out_reference_seeds") or SIZE["reference_seeds"]))
SIZE_CHECK_SEEDS = list(range(SIZE.get("check_seeds", 1)))


def size_reference_files(d):
    """The reference starts of diameter d (a diameter_str): held-out sizes have their own count."""
    seeds = SIZE_HELD_SEEDS if d in SIZE_HELD else SIZE_SEEDS
    return [run_file("size_reference", d=d, seed=s) for s in seeds]


def size_map_inputs(wildcards):
    """The k_map table's inputs: a search where the map needs one (mps.study.size_k.map_method)."""
    require_2d("size_k")
    from mps.study.size_k import map_method   # here: size_k imports the solver (numba, xarray)
    return [run_file("size_search", d=d, l0=l0) for d in SIZE_D for l0 in SIZE_L0
            if map_method(config, float(l0), float(d)) == "search"]


def size_check_files():
    return [run_file("size_check", model=m, d=d, l0=l0, seed=s) for m in ("constant", "size")
            for d in SIZE_HELD for l0 in SIZE_L0 if l0 != REF_L0
            and droplet_particle_count(float(l0) * 1e-3, float(d) * 1e-3) >= 1
            for s in SIZE_CHECK_SEEDS]


def size_flow_files():
    require_2d("size_k")
    check_flows("size_k")
    return [run_file("size_flow", l0=study.l0_str(c["l0_mm"]), q=study.inflow_str(q), seed=s)
            for c in SIZE["flow_cases"] for q in SIZE["flow_inflow_mm2_s"] for s in range(SIZE["flow_seeds"])]


def runtime_size_droplet(wildcards, attempt):
    l0 = float(getattr(wildcards, "l0", REF["l0_mm"]))
    n = droplet_particle_count(l0 * 1e-3, float(wildcards.d) * 1e-3)
    return attempt * max(5, math.ceil(4 * (0.1 * n + 1.0) * config["t_end_s"] / 2.0 / 60))


def size_reference_k():
    return float(REF["k"]) if REF["k"] is not None else archived_k(REF["l0_mm"])


# what each size-k run reads beyond its file name (common.smk, "what a run reads")
SIZE_REFERENCE_SETTINGS = study.settings_key(study.run_kwargs(config), REF, SIZE["perturb_l0"])
SIZE_SEARCH_SETTINGS = study.settings_key(study.run_kwargs(config), study.search_settings(config),
                                          OPT["angle_deg"])
SIZE_CHECK_SETTINGS = study.settings_key(study.run_kwargs(config), OPT["angle_deg"], SIZE["perturb_l0"])
SIZE_FLOW_SETTINGS = study.settings_key(study.flow_numerics(config), FREF["angle_deg"], FREF["t_end_s"],
                                        FREF["line_mm"], FREF["inlet"])
