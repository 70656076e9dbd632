# The droplet study of the paper in three dimensions (docs/design.md §5.3; README
# "Three dimensions"): the same rules, a sphere 4.8 mm across on the plane z = 0.
#   snakemake --workflow-profile workflow/profiles/default --configfile config/config3d.yaml
# Merged over config/config.yaml (a list replaces the whole list). What differs:
# - the reference is the finest l0 the budget allows, 0.4 mm (905 particles); its k
#   is the one giving the paper's 0.47 m/s, as in 2D;
# - 1 s of sliding, the terminal velocity the mean over the last 0.3 s: a 3D droplet
#   is terminal by about 0.7 s (the drift table and fig_drift show it per l0), and a
#   3D particle-step costs 3-4 times a 2D one (README "Three dimensions");
# - the optimal k at Table 2's l0 from 0.4 mm up (N = 905, 463, 113, 79, 58, 24, 6,
#   2, 1: `mps droplet --dim 3` prints N);
# - no flow (the flow scene is 2D) and no Fig. 4 shapes table (2D positions);
# - dims_compare: the 2D study's tables (compare_2d_dir) beside these.

results_dir: results/study3d
dim: 3
compare_2d_dir: results
t_end_s: 1.0
terminal_window_s: 0.3

reference:
  l0_mm: 0.400

# terminal velocity against slope angle and k, at 0.5 mm (half the cost of 0.4 mm; the
# search's sweep at 0.4 mm is the velocity against k at the reference, fig_search)
angle_k:
  l0_mm: 0.500
  angles_deg: [30, 50, 70]
  k: [10, 20]
  snapshot_time_s: 1.0

optimal_k:
  l0_mm: [0.400, 0.500, 0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  mode_f_count: 3             # as in 2D: Mode F below 0.9 mm; the data-driven split is reported beside it

shapes:
  l0_mm: []

# the terminal velocity against dt (snakemake ... --configfile config/config3d.yaml
# dt_convergence; README "Time step"): 1.0 mm (58 particles) at its 3D optimal k
dt_convergence:
  cases:
    - {l0_mm: 1.000, k: 12.995}
  dt_s: [5.0e-5, 2.5e-5, 1.0e-5]

flow:
  cases: []
  hard_cases: []
