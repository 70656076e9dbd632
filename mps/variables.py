"""Every output variable's metadata, in one place, and the one function that
finishes a Dataset (variable attributes, parameters, provenance).

VARIABLES maps a variable name to (units, long_name[, CF standard_name]);
units None for labels and strings (no unit to state). A few names mean
something narrower in one table: CONTEXT[table][name] overrides for that
table. `finish_dataset` fails on a variable it does not know, so a new output
cannot leave without its metadata.
"""

import json

from .provenance import provenance_attrs

NONE = None
TW = "mean over the terminal window"

VARIABLES = {
    # ---- coordinates and labels
    "time": ("s", "time", "time"),
    "l0_mm": ("mm", "initial particle distance l0"),
    "angle_deg": ("degree", "slope angle alpha"),
    "k": ("1", "roughness parameter k (Hattori et al., paper eq. 15)"),
    "seed": ("1", "seed of the run's random start (droplet: start perturbation; flow: port schedule)"),
    "perturb_l0": ("1", "start perturbation, in l0"),
    "stage": (NONE, "search stage (bracket, expand, refine, perturbed, verify)"),
    "status": (NONE, "run status (ok, or the reason the run stopped)"),
    "run": (NONE, "run index"),
    "particle": (NONE, "particle index (NaN: none)"),
    "case": (NONE, "Table 3 case (10+: l0 = 0.5 mm hard cases)"),
    "mode": (NONE, "mode: F, the n_f smallest l0 (finer), C, the others (coarser)"),
    "mode_by_contact": (NONE, "mode from the wall-contact fraction at k_opt"),
    "snapshot_time": ("s", "snapshot time"),
    # ---- droplet run: time series
    "vx": ("m s-1", "mean x-velocity (down the slope) of the main cluster"),
    "vy": ("m s-1", "mean y-velocity (normal to the wall) of the main cluster"),
    "cx": ("m", "centroid x of the main cluster"),
    "cy": ("m", "centroid y (height above the wall) of the main cluster"),
    "contact_fraction": ("1", "wall-contact fraction: main-cluster particles within 1.5 l0 of the wall"),
    "n_main": ("1", "particles in the main cluster"),
    "n_detached": ("1", "particles outside the main cluster"),
    "max_speed": ("m s-1", "largest particle speed"),
    "snapshot_x": ("m", "particle x (along the slope)"),
    "snapshot_y": ("m", "particle y (height above the wall)"),
    "snapshot_vx": ("m s-1", "particle x-velocity"),
    "snapshot_vy": ("m s-1", "particle y-velocity"),
    # 3D droplet (docs/design.md §5.1): the wall normal is z, y runs across the slope (CONTEXT["droplet3d"])
    "vz": ("m s-1", "mean z-velocity (normal to the wall) of the main cluster"),
    "cz": ("m", "centroid z (height above the wall) of the main cluster"),
    "snapshot_z": ("m", "particle z (height above the wall)"),
    "snapshot_vz": ("m s-1", "particle z-velocity"),
    "volume_mm3": ("mm3", "droplet volume N l0^3 (3D)"),
    # ---- droplet run: scalars
    "terminal_velocity": ("m s-1", "terminal velocity: mean of vx over the final window"),
    "terminal_drift": ("m s-2", "least-squares slope of vx over the terminal window"),
    "contact_fraction_terminal": ("1", f"wall-contact fraction, {TW}"),
    "n_particles": ("1", "particles in the droplet"),
    "n_detached_max": ("1", "largest number of detached particles seen"),
    "volume_mm2": ("mm2", "droplet volume N l0^2 (2D: area)"),
    "steps": ("1", "time steps taken"),
    "wall_time_s": ("s", "wall-clock time of the time loop (compile excluded if cached)"),
    "particle_steps_per_s": ("s-1", "particle-steps per second"),
    "cg_iterations_mean": ("1", "mean conjugate-gradient iterations per solve"),
    "advancing_angle": ("degree", "advancing (downslope) contact angle at the snapshot"),
    "receding_angle": ("degree", "receding (upslope) contact angle at the snapshot"),
    "contact_angle_rows": ("1", "particle rows the contact angles use"),
    "k_main_cluster": ("1", "roughness k of the main cluster's particles at the end (size-aware k)"),
    "crossing_k": ("1", "roughness k the map gives the crossing particle's cluster size (size-aware k)"),
    "contact_angle_hysteresis": ("degree", "advancing minus receding contact angle"),
    # ---- flow run
    "n_alive": ("1", "particles in the domain"),
    "n_created": ("1", "particles created so far"),
    "n_crossed": ("1", "measurement-line crossings so far"),
    "mean_vx": ("m s-1", "mean x-velocity of all particles in the domain"),
    "crossing_time": ("s", "time of the crossing (interpolated in the step)"),
    "crossing_id": ("1", "particle id (creation order)"),
    "crossing_vx": ("m s-1", "x-velocity (down the slope) at the line"),
    "crossing_vy": ("m s-1", "y-velocity (normal to the wall) at the line"),
    "crossing_height": ("m", "height above the wall at the line", "height"),
    "line_vx_mean": ("m s-1", "mean x-velocity of the crossings"),
    "line_vx_std": ("m s-1", "standard deviation (population) of the crossing x-velocities"),
    "line_count": ("1", "crossings of the measurement line (N_m of this seed)"),
    "created": ("1", "particles created"),
    "scheduled": ("1", "particles due by the end of the run"),
    "alive": ("1", "particles in the domain at the end"),
    "removed_end": ("1", "particles removed past the end of the slope"),
    "removed_out": ("1", "particles removed leaving the domain box"),
    "ejections": ("1", "particles thrown out of the water: faster than the ejection speed (3 x 0.47 "
                  "m/s) while detached (no neighbour within re, off the wall), or ever higher than "
                  "the band (the inlet's top port + 10 mm) anywhere on the slope"),
    "fast_particles": ("1", "particles ever faster than the ejection speed, anywhere (splashes "
                       "included)"),
    "crossing_cluster_size": ("1", "particles in the cluster (connected within re) the crossing "
                              "particle belongs to"),
    "crossing_cluster_top": ("m", "top height above the wall of the crossing particle's cluster"),
    "deferred": ("1", "creation attempts deferred: every port blocked"),
    "queue_end": ("1", "creations still waiting at the end"),
    "queue_max": ("1", "largest number of waiting creations"),
    "delivered_inflow_mm2_s": ("mm2 s-1", "delivered inflow: created l0^2 / t"),
    # ---- flow run with frames kept (mps.frames; CF contiguous ragged array)
    "frame_time": ("s", "time of the frame", "time"),
    "frame_count": ("1", "particles in the frame (sample_dimension: frame_particle)"),
    "frame_start": ("1", "index of the frame's first particle along frame_particle"),
    "frame_x": ("m", "particle x (along the slope, down) in the frame"),
    "frame_y": ("m", "particle y (height above the wall) in the frame"),
    "frame_vx": ("m s-1", "particle x-velocity (down the slope) in the frame"),
    "frame_vy": ("m s-1", "particle y-velocity (normal to the wall) in the frame"),
    "frame_id": ("1", "particle id (creation order) in the frame"),
    # ---- optimal-k search and table
    "k_opt": ("1", "optimal roughness parameter k (terminal velocity = target)"),
    "k_opt_std": ("1", "scatter (std) of k_opt over perturbed starts (0: regular point, one run)"),
    "velocity_at_k_opt": ("m s-1", "terminal velocity at k_opt (mean over seeds where repeated)"),
    "velocity_std": ("m s-1", "std of the terminal velocity over seeds at k_opt"),
    "residual": ("m s-1", "terminal velocity minus the target"),
    "residual_rel": ("1", "residual / target"),
    "n_crossings": ("1", "crossings of the target by the exact-start velocity curve"),
    "k_cross_min": ("1", "smallest k where a velocity curve (exact start, each seed, their mean) "
                         "crosses the target"),
    "k_cross_max": ("1", "largest k where a velocity curve crosses the target"),
    "spread_k": ("1", "k_cross_max - k_cross_min (0 for a single crossing of a single curve)"),
    "velocity_spread": ("m s-1", "range of the velocities of all runs within one sweep step of k_opt"),
    "contact_fraction_min": ("1", "smallest wall-contact fraction near k_opt"),
    "contact_fraction_max": ("1", "largest wall-contact fraction near k_opt"),
    "k_first_guess": ("1", "first guess of the bracketing sweep"),
    "k_theory": ("1", "Mode C theory k = coef l0^2 (eq. 18)"),
    "n_runs": ("1", "droplet runs of the search"),
    "n_seeds": ("1", "starts run at k_opt"),
    "target_velocity": ("m s-1", "target terminal velocity (the reference droplet's, paper 3.2)"),
    "search_wall_time_s": ("s", "wall time of the search"),
    "search_status": (NONE, "ok, irregular (non-monotonic / several crossings) or not_bracketed"),
    "search_notes": (NONE, "what the search noticed"),
    # ---- mode fits
    "slope": ("1", "slope of log10 k against log10 l0"),
    "intercept": ("1", "intercept of log10 k (l0 in mm)"),
    "prefactor": ("1", "10^intercept: k = prefactor * l0_mm^slope"),
    "r_squared": ("1", "coefficient of determination R^2 of the log-log fit"),
    "residual_std": ("1", "std of the log10 k residuals (scatter about the fit)"),
    "n": ("1", "points in the fit"),
    "members": (NONE, "l0 (mm) of the points in the fit"),
    "excluded": (NONE, "l0 (mm) left out: no k_opt found"),
    "theory_coefficient": ("mm-2", "eq. 18-19 Mode C theory k / l0^2 (l0 in mm), solver constants"),
    "theory_ratio_mean": ("1", "mean of k_opt / (coef l0^2) over Mode C"),
    "theory_log_rms": ("1", "rms of log10(k_opt / (coef l0^2)) over Mode C"),
    "split_n_small": ("1", "data-driven split: points in the smaller-l0 group (least total SSE)"),
    "split_l0_boundary": ("mm", "geometric mean of the two l0 either side of the data-driven split"),
    "split_sse": ("1", "total SSE at the data-driven split"),
    "paper_split_sse": ("1", "total SSE at the paper's split"),
    "split_agrees_with_paper": ("1", "1 if the data-driven split is the paper's (n_f smallest: Mode F)"),
    "split_candidates_n_small": ("1", "candidate split: points in the smaller-l0 group"),
    "split_candidates_sse": ("1", "total SSE of the candidate split"),
    "contact_split_n_small": ("1", "points in Mode F by the wall-contact fraction at k_opt"),
    "contact_split_agrees_with_paper": ("1", "1 if the contact-fraction modes are the paper's split"),
    # ---- shapes, drift
    "x": ("mm", "x along the slope, relative to the main cluster's centroid"),
    "y": ("mm", "height above the wall"),
    "velocity": ("m s-1", "mean x-velocity of the main cluster at the end of the run"),
    "relative_change": ("1", "drift times window length over the terminal velocity"),
    "window_start_s": ("s", "start of the terminal window"),
    "window_end_s": ("s", "end of the terminal window"),
    # ---- flow table
    "inflow_mm2_s": ("mm2 s-1", "inflow Q"),
    "hard_case": ("1", "1 for the l0 = 0.5 mm hard cases (not in Table 3)"),
    "seed_mean": ("m s-1", "mean crossing x-velocity of one seed"),
    "seed_std": ("m s-1", "std (population) of the crossing x-velocities of one seed"),
    "seed_count": ("1", "crossings of the line in one seed"),
    "seed_created": ("1", "particles created in one seed"),
    "seed_ejections": ("1", "ejected particles in one seed"),
    "seed_delivered_inflow": ("mm2 s-1", "delivered inflow of one seed: created l0^2 / t"),
    "seed_wall_time_s": ("s", "wall-clock time of one seed's time loop"),
    "seed_ok": ("1", "1 if the seed's run finished without divergence"),
    "vx_mean": ("m s-1", "mean x-velocity of every crossing of every seed (Fig. 7-8 point)"),
    "vx_std": ("m s-1", "std (population) of every crossing of every seed (Fig. 7-8 bar)"),
    "n_m": ("1", "N_m: crossings of the line over all seeds"),
    "seed_mean_mean": ("m s-1", "mean of the seeds' means"),
    "seed_mean_std": ("m s-1", "std of the seeds' means (seed-to-seed scatter)"),
    "n_seeds_ok": ("1", "seeds that finished without divergence"),
    "ejections_total": ("1", "ejected particles over all seeds"),
    "delivered_inflow_mean": ("mm2 s-1", "delivered inflow, mean over seeds"),
    # ---- speed against error
    "droplet_l0_mm": ("mm", "initial particle distance l0"),
    "droplet_k": ("1", "roughness parameter k used"),
    "droplet_dt_s": ("s", "time step"),
    "droplet_n_particles": ("1", "particles in the droplet"),
    "droplet_particle_steps": ("1", "particles times steps"),
    "droplet_wall_time_s": ("s", "wall-clock time of the time loop (one core)"),
    "droplet_terminal_velocity": ("m s-1", "terminal velocity: mean of vx over the final window"),
    "droplet_k_kind": (NONE, "k used: opt = optimal k of that l0, theory = eq. 18 coef l0^2, "
                             "refk = the reference's k"),
    "droplet_status": (NONE, "run status"),
    "droplet_rel_error": ("1", "terminal velocity error relative to the finest reference"),
    "dt_l0_mm": ("mm", "initial particle distance l0"),
    "dt_dt_s": ("s", "time step"),
    "dt_k": ("1", "roughness parameter k used"),
    "dt_wall_time_s": ("s", "wall-clock time of the time loop (one core)"),
    "dt_terminal_velocity": ("m s-1", "terminal velocity: mean of vx over the final window"),
    "dt_steps": ("1", "time steps taken"),
    "dt_status": (NONE, "run status"),
    "dt_stable": ("1", "1 if the run finished without divergence"),
    "dt_rel_error": ("1", "terminal velocity error relative to the smallest dt"),
    "flow_l0_mm": ("mm", "initial particle distance l0"),
    "flow_inflow_mm2_s": ("mm2 s-1", "inflow Q"),
    "flow_vx_mean": ("m s-1", "mean line velocity over all seeds"),
    "flow_wall_time_s": ("s", "mean wall-clock time of one run (one seed)"),
    "flow_rel_deviation": ("1", "mean line velocity relative to the finest l0 at that inflow"),
    # ---- the ejected particles, traced (mps.ejections)
    "ejection_id": ("1", "id of the ejected particle"),
    "ejection_time_s": ("s", "time at which the run first flags the particle as ejected"),
    "ejection_age_s": ("s", "time from the particle's creation to its flag"),
    "ejection_x_mm": ("mm", "position down the slope when flagged"),
    "ejection_height_mm": ("mm", "height above the wall when flagged"),
    "ejection_speed_m_s": ("m s-1", "speed when flagged"),
    "ejection_vx_m_s": ("m s-1", "x-velocity (down the slope) when flagged"),
    "ejection_vy_m_s": ("m s-1", "y-velocity (away from the wall) when flagged"),
    "ejection_energy_bound_m_s": ("m s-1", "energy bound: speed of a frictionless slide from its "
                                  "creation at the inlet's speed, sqrt(u_in^2 + 2 g (sin a dx - cos a dy))"),
    "ejection_above_energy_bound": ("1", "1: faster than kick_margin x the energy bound (kicked)"),
    "ejection_near_n": ("1", "particles within 5 l0 when flagged"),
    "ejection_near_speed_max_m_s": ("m s-1", "fastest particle within 5 l0 when flagged (NaN: none)"),
    "ejection_near_speed_mean_m_s": ("m s-1", "mean speed of the particles within 5 l0 (NaN: none)"),
    "ejection_own_speed_max_before_m_s": ("m s-1", "the particle's fastest speed over the history "
                                          "window before its flag"),
    "traced_total": ("1", "ejected particles the trace recorded, all seeds"),
    "untraced_total": ("1", "ejected particles flagged in the step they left the domain (removed "
                       "before the trace sees them): ejections_total - traced_total"),
    "above_band_total": ("1", "of them flagged above the band (eject_height_m), all seeds"),
    "fast_detached_total": ("1", "of them below the band, flagged fast (> eject_speed_m_s) while "
                            "detached, all seeds"),
    "kicked_total": ("1", "of them faster than kick_margin x the energy bound (energy the method put "
                     "in), all seeds"),
    "with_water_near_fraction": ("1", "fraction of them with a particle within 5 l0 when flagged"),
    "ejection_speed_median_m_s": ("m s-1", "median speed of the ejected particles when flagged"),
    "speed_over_bound_median": ("1", "median of speed / energy bound of the ejected particles"),
    "speed_over_bound_max": ("1", "largest speed / energy bound of the ejected particles"),
    "ejection_height_median_mm": ("mm", "median height above the wall of the ejected particles"),
    "ejection_x_min_mm": ("mm", "smallest x (down the slope) at which a particle was flagged"),
}

# Where a name means something narrower in one table (the table's name as in results/tables/).
_TERMINAL = {"contact_fraction": ("1", f"wall-contact fraction, {TW}")}
CONTEXT = {
    "angle_k": _TERMINAL,
    "reference": _TERMINAL,
    "shapes": {**_TERMINAL, "vx": ("m s-1", "particle x-velocity at the snapshot")},
    "optimal_k": {"contact_fraction": ("1", f"wall-contact fraction at k_opt, {TW}")},
    "optimal_k_runs": _TERMINAL,
    "search": {"contact_fraction": ("1", f"wall-contact fraction at k_opt, {TW}"),
               "run_contact_fraction": ("1", f"wall-contact fraction, {TW}")},
}

CONTEXT["droplet3d"] = {
    "vy": ("m s-1", "mean y-velocity (across the slope) of the main cluster"),
    "cy": ("m", "centroid y (across the slope) of the main cluster"),
    "snapshot_y": ("m", "particle y (across the slope)"),
    "snapshot_vy": ("m s-1", "particle y-velocity (across the slope)"),
}

CONTEXT["dims_compare"] = {
    "dim": ("1", "dimension of the study (2: the paper's, 3: config/config3d.yaml)"),
    "contact_fraction": ("1", f"wall-contact fraction at k_opt, {TW}"),
    "theory_coefficient": ("1", "eq. 18 k / l0^2 (l0 in mm) from that dimension's constants"),
    "theory_ratio": ("1", "k_opt / (eq. 18 coefficient l0^2): 1 where Mode C follows eq. 18"),
    "fit_slope": ("1", "slope of log10 k_opt against log10 l0, per mode"),
    "fit_prefactor": ("1", "10^intercept of the mode's fit: k = prefactor * l0_mm^slope"),
    "fit_r_squared": ("1", "R^2 of the mode's log-log fit"),
    "fit_residual_std": ("1", "std of the mode's log10 k residuals"),
    "fit_n": ("1", "points in the mode's fit"),
}

CONTEXT["dt_convergence"] = {
    "dt_s": ("s", "time step"),
    "relaxation": (NONE, "Poisson relaxation below the reference step: per-step (the paper's "
                         "factor at every dt), scaled ((dt / reference step)^2), either (dt at or "
                         "above the reference step: the two are one run)"),
    "start": ("1", "start of the run: 0 the exact Table 2 layout, 1.. displaced (seed = start)"),
    "relaxation_effective": ("1", "the factor on the Poisson source term the run used "
                                  "(params.effective_relaxation)"),
}

CONTEXT["stability"] = {
    "case": (NONE, "case of the stability suite"),
    "name": (NONE, "what the case tries"),
    "t_end_s": ("s", "simulated time"),
    "theta_deg": ("degree", "static contact angle"),
    "dt_s": ("s", "time step"),
    "lone": ("1", "1: one particle at the resting height"),
    "expect": (NONE, "expected outcome: ok, or the reason the solver must stop"),
    "quick": ("1", "1: in the quick suite"),
    "numerics": (NONE, "Numerics changed from the defaults (JSON)"),
    "diverged": ("1", "1 if the run stopped with a reason"),
    "as_expected": ("1", "1 if the outcome is the expected one"),
    "diverged_time_s": ("s", "time the run stopped (-1: it did not)"),
    "particles_accounted": ("1", "1 if no particle was lost"),
    "finite_samples": ("1", "1 if every sample is finite"),
    "max_speed_m_s": ("m s-1", "largest particle speed"),
    "terminal_velocity_m_s": ("m s-1", "terminal velocity: mean of vx over the final window"),
    "dt_capillary_limit_s": ("s", "capillary time-step limit (Brackbill)"),
    "dt_viscous_limit_s": ("s", "viscous time-step limit"),
    "dt_friction_explicit_limit_s": ("s", "time-step limit of explicit wall friction (dt gamma < 1)"),
}

CONTEXT["flow_reference"] = {
    "case": (NONE, "case index (inlet, l0, k, inflow)"),
    "velocity_bin": ("m s-1", "centre of a 25 mm/s velocity bin"),
    "size_class": (NONE, "cluster-size class of the crossing particle (particles)"),
    "inlet": (NONE, "inlet family (mps flow --inlet)"),
    "inflow_mm2_s": ("mm2 s-1", "inflow Q"),
    "vx_mean": ("m s-1", "mean x-velocity of all crossings of all seeds"),
    "vx_std": ("m s-1", "standard deviation (population) of the crossing x-velocities"),
    "seed_mean_std": ("m s-1", "std (population) of the seeds' own line means (seed-to-seed scatter; "
                      "NaN with one seed)"),
    "n_m": ("1", "crossings of the line, all seeds (N_m)"),
    "single_fraction": ("1", "fraction of crossings by single particles (cluster of 1)"),
    "one_layer_fraction": ("1", "fraction of crossings by one-layer clusters (chains on the wall)"),
    "wall_contact_fraction": ("1", "fraction of crossing particles touching the wall (< 1.5 l0)"),
    "cluster_size_median": ("1", "median size of the crossing particles' clusters"),
    "layers_median": ("1", "median layers (round(top / l0)) of the crossing particles' clusters"),
    "ejections_total": ("1", "ejected particles (fast while detached, or above the band), all seeds"),
    "fast_total": ("1", "particles ever faster than 3 x 0.47 m/s, splashes included, all seeds"),
    "delivered_inflow_mean": ("mm2 s-1", "delivered inflow (created l0^2 / t), mean over seeds"),
    "queue_end_total": ("1", "creations still waiting at the end (inlet clogged), all seeds"),
    "wall_time_mean_s": ("s", "wall-clock time of one run's time loop, mean over seeds"),
    "particle_steps_per_s_mean": ("s-1", "particle-steps per second, mean over seeds"),
    "alive_max": ("1", "most particles in the domain at a sample time, any seed"),
    "runs": ("1", "runs of the case"),
    "runs_ok": ("1", "runs that ended with status ok"),
    "velocity_histogram": ("1", "crossings per velocity bin, all seeds"),
    "size_class_count": ("1", "crossings per cluster-size class, all seeds"),
    "reference_vx_mean": ("m s-1", "mean crossing x-velocity of the reference"),
    "reference_vx_std": ("m s-1", "std of the reference's crossing x-velocities"),
    "wasserstein1_m_s": ("m s-1", "Wasserstein-1 distance between the case's and the reference's "
                         "velocity distributions"),
    "reference_wall_time_mean_s": ("s", "wall time of one reference run, mean over seeds"),
    "mean_error": ("1", "relative error of the mean against the reference"),
    "mean_error_se": ("1", "standard error of mean_error from both cases' seed-to-seed scatter "
                      "(NaN unless both have 2 seeds or more)"),
    "std_error_m_s": ("m s-1", "std minus the reference's std"),
    "wall_time_ratio": ("1", "reference wall time / case wall time"),
    "onset_inflow_mm2_s": ("mm2 s-1", "smallest inflow from which the mean stays more than 2 % above "
                           "the lowest inflow's"),
    "b_growth": ("1", "exponent b of u ~ Q^b from the last flat inflow on (laminar film: 2/3)"),
    "b_all": ("1", "exponent b of u ~ Q^b over every inflow"),
    "single_speed_m_s": ("m s-1", "terminal speed of a lone wall particle (eq. 17-18)"),
    "one_layer_capacity_mm2_s": ("mm2 s-1", "most one layer of wall particles carries: u_single l0"),
    "n_inflows": ("1", "inflows measured"),
}

# the size-aware k (mps.study.size_k); its flow table shares the flow reference's names
CONTEXT["size_k"] = {
    **CONTEXT["flow_reference"],
    "diameter_mm": ("mm", "droplet diameter D (N = round(pi D^2 / (4 l0^2)) particles)"),
    "k_model": (NONE, "roughness model: constant (one k per l0) or size (k by cluster size, k_map)"),
    "start_velocity": ("m s-1", "terminal velocity of one start (seed 0 the exact layout, others perturbed)"),
    "start_contact_fraction": ("1", f"wall-contact fraction of one start, {TW}"),
    "start_drift": ("m s-2", "least-squares slope of vx over the terminal window, one start"),
    "start_wall_time_s": ("s", "wall-clock time of one start's time loop"),
    "u_ref": ("m s-1", "reference velocity u_ref(D): mean terminal velocity of the reference starts"),
    "u_ref_std": ("m s-1", "standard deviation of the reference starts' terminal velocities"),
    "u_ref_exact": ("m s-1", "terminal velocity of the exact (unperturbed) reference start"),
    "held_out": ("1", "size not calibrated by the map (checked against its own u_ref)"),
    "curve_only": ("1", "size on the u_ref curve only (no k search; the map interpolates along it)"),
    "k_opt": ("1", "optimal k: the droplet of D at l0 slides at u_ref(D)"),
    "k_opt_std": ("1", "scatter of k_opt over perturbed starts (irregular searches)"),
    "velocity_at_k_opt": ("m s-1", "terminal velocity at k_opt"),
    "residual_rel": ("1", "(velocity at k_opt - u_ref) / u_ref"),
    "contact_fraction": ("1", "wall-contact fraction at k_opt"),
    "target_velocity": ("m s-1", "the search's target, u_ref(D)"),
    "method": (NONE, "how k_opt was found: reference, single_particle (eq. 18), search, no_particle"),
    "search_status": (NONE, "search status (ok, irregular, not_bracketed; no_root: no k reaches "
                            "u_ref, k_opt is the k whose starts' mean comes closest; empty: no search)"),
    "k_theory_single": ("1", "eq. 18: the k with which a lone particle at l0 slides at u_ref(D)"),
    "curve_diameter_mm": ("mm", "droplet diameter of the u_ref curve (calibrated and curve-only sizes)"),
    "u_ref_curve": ("m s-1", "u_ref(D) on the curve the size model interpolates along"),
    "u_ref_curve_std": ("m s-1", "scatter of the reference starts at each curve diameter"),
    "mode_c": ("1", "Mode C at k_opt: one particle, or wall-contact fraction >= optimal_k.contact_mode_c"),
    "k_single": ("1", "eq. 18: the k of a lone particle, from u_ref at its equivalent diameter"),
    "u_ref_single": ("m s-1", "u_ref at a lone particle's equivalent diameter sqrt(4/pi) l0"),
    "mode_c_slope": ("1", "slope of log k_opt against log l0 over the Mode C points of D"),
    "mode_c_first_l0_mm": ("mm", "smallest l0 at which the droplet of D is in Mode C"),
    "terminal_velocity": ("m s-1", "terminal velocity of the held-out droplet: mean of its starts"),
    "terminal_velocity_std": ("m s-1", "standard deviation of the held-out droplet's starts"),
    "n_starts": ("1", "starts that ended ok"),
    "k_used": ("1", "k of the run: the constant, or the main cluster's k at the end (size model); "
                    "mean of the starts"),
    "start_k_used": ("1", "k of one start (constant, or the main cluster's k at the end)"),
    "error_rel": ("1", "(terminal velocity - u_ref(D)) / u_ref(D)"),
    "start_error_rel": ("1", "(one start's terminal velocity - u_ref(D)) / u_ref(D)"),
    "within_scatter": ("1", "error within the reference's scatter (within_scatter_rule)"),
    "within_scatter_tolerance": ("m s-1", "the held-out check's tolerance max(2 u_ref_std, rel_tol u_ref)"),
    "volume_ratio": ("1", "droplet volume on the lattice N l0^2 / (pi D^2 / 4)"),
}

PREFIXES = ("run_",)   # run_<name>: a search's per-run column, the same metadata as <name>


def lookup(name, context=None):
    """(units, long_name, standard_name or None) of a variable."""
    entry = (CONTEXT.get(context) or {}).get(name) or VARIABLES.get(name)
    if entry is None:
        for pre in PREFIXES:
            if name.startswith(pre):
                return lookup(name[len(pre):], context)
        raise KeyError(f"output variable {name!r} has no metadata in mps.variables.VARIABLES")
    units, long_name = entry[0], entry[1]
    return units, long_name, entry[2] if len(entry) > 2 else None


def set_attrs(var, name, context=None):
    units, long_name, standard_name = lookup(name, context)
    var.attrs["long_name"] = long_name
    if units is not None:
        var.attrs["units"] = units
    if standard_name is not None:
        var.attrs["standard_name"] = standard_name


def describe(ds, context=None):
    """Set every variable's units, long_name and standard_name from the registry."""
    for name, var in ds.variables.items():
        set_attrs(var, name, context)
    return ds


def finish_dataset(ds, title, config=None, sources=None, context=None, params=None, history=True,
                   writer="mps.study"):
    """Variable attributes from the registry, the run's parameters (param_*), CF global
    attributes, provenance, the config (as JSON) and the number of source files."""
    describe(ds, context)
    if params is not None:
        ds.attrs.update({f"param_{k}": v for k, v in params.as_attrs().items()})
    ds.attrs.update({"title": title, "Conventions": "CF-1.8", "institution": "mps-wallflow study",
                     "source": "mps (Numba MPS solver)"})
    ds.attrs.update(provenance_attrs())
    if sources is not None:
        ds.attrs["n_source_files"] = len(sources)
    return keep_config(ds, config, history, writer, replace_history=True)


def keep_config(ds, config, history=True, writer="mps.study", replace_history=False):
    """The config (as JSON) and a history line (kept if the Dataset has one, unless
    replace_history): for finish_dataset, and for tables finished by their own builders
    to which the workflow adds its config."""
    if config is not None:
        ds.attrs["config"] = json.dumps(config, sort_keys=True, default=str)
    if history and (replace_history or "history" not in ds.attrs):
        ds.attrs["history"] = f"{ds.attrs.get('created_utc', '')} written by {writer}"
    return ds
