# A tiny version of config/config.yaml that runs every rule in a few minutes on
# 2 cores: coarse l0 only, 0.5 s runs, 2 seeds, few k. Not physics: a smoke test.
#   snakemake --workflow-profile workflow/profiles/default --configfile config/quick.yaml
# Only what differs from config/config.yaml, which the Snakefile always reads first:
# Snakemake merges this file over it key by key (nested sections too; a list
# replaces the whole list).

results_dir: results_quick
t_end_s: 0.5
terminal_window_s: 0.2

reference:
  l0_mm: 1.000

angle_k:
  l0_mm: 0.800
  angles_deg: [30, 50, 70]
  k: [10, 20]
  snapshot_time_s: 0.5

optimal_k:
  l0_mm: [0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  mode_f_count: 3
  bracket_points: 3
  max_expansions: 4
  rel_tol: 0.02
  max_refine: 2
  perturb_seeds: 2

shapes:
  l0_mm: [0.800, 1.345, 4.254]
  time_s: 0.5

flow:
  seeds: 2
  hard_seeds: 1
  t_end_s: 0.5
  line_mm: 100.0         # past the inlet ports at every l0 (53 mm at 4.254 mm)
  cases:
    - {case: 1, l0_mm: 0.500, k: 19, inflow_mm2_s: 83.3}
    - {case: 2, l0_mm: 1.000, k: 15, inflow_mm2_s: 83.3}
    - {case: 3, l0_mm: 1.000, k: 15, inflow_mm2_s: 167}
    - {case: 6, l0_mm: 4.254, k: 250, inflow_mm2_s: 83.3}
    - {case: 7, l0_mm: 4.254, k: 250, inflow_mm2_s: 167}
  hard_cases:
    - {case: 10, l0_mm: 0.500, k: 19, inflow_mm2_s: 167}

speed_error:
  finest_l0_mm: 0.700
  finest_dt_s: 5.0e-5
  theory_l0_mm: [2.127, 4.254]
  dt_l0_mm: [1.000]
  dt_s: [2.5e-5, 5.0e-5, 2.0e-4]
