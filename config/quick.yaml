# A tiny version of config/config.yaml that runs every rule in a few minutes on
# 2 cores: coarse l0 only, 0.5 s runs, 2 seeds, few k. Not physics: a smoke test.
#   snakemake --configfile config/quick.yaml --config results_dir=results_quick

results_dir: results_quick
t_end_s: 0.5
dt_s: 5.0e-5
sample_dt_s: 0.005
terminal_window_s: 0.2
numerics: {}
target_velocity_m_s: 0.47

reference:
  l0_mm: 1.000
  angle_deg: 50.0
  k: null

angle_k:
  l0_mm: 0.800
  angles_deg: [30, 50, 70]
  k: [10, 20]
  snapshot_time_s: 0.5

optimal_k:
  angle_deg: 50.0
  l0_mm: [0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  mode_f_count: 3
  mode_f_k: 14.0
  bracket_points: 3
  bracket_ratio: 1.4142136
  max_expansions: 4
  rel_tol: 0.02
  max_refine: 2
  nonmonotonic_tol: 0.02
  contact_mode_c: 0.5
  perturb_l0: 0.02
  perturb_seeds: 2

shapes:
  l0_mm: [0.800, 1.345, 4.254]
  time_s: 0.5

flow:
  seeds: 2
  hard_seeds: 1
  t_end_s: 0.5
  line_mm: 100.0         # past the inlet ports at every l0 (53 mm at 4.254 mm)
  angle_deg: 50.0
  use_optimal_k: false
  fig7_inflow_mm2_s: 83.3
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
