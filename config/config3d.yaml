# The droplet study of the paper in three dimensions (docs/design.md §5.3; README
# "Three dimensions"): the same rules, a sphere 4.8 mm across on the plane z = 0.
#   snakemake --workflow-profile workflow/profiles/default --configfile config/config3d.yaml
# Merged over config/config.yaml (a list replaces the whole list). What differs:
# - the reference is the finest l0 the budget allows, 0.4 mm (905 particles, about
#   3 min per 2 s run on one core); its k is the one giving the paper's 0.47 m/s,
#   as in 2D;
# - the optimal k at Table 2's l0 from 0.4 mm up (N = 905, 463, 113, 79, 58, 24, 6,
#   2, 1: `mps droplet --dim 3` prints N);
# - no flow (the flow scene is 2D) and no Fig. 4 shapes table (2D positions);
# - dims_compare: the 2D study's tables (compare_2d_dir) beside these.

results_dir: results/study3d
dim: 3
compare_2d_dir: results

reference:
  l0_mm: 0.400

# terminal velocity against slope angle and k at the 3D reference spacing
angle_k:
  l0_mm: 0.400
  angles_deg: [30, 50, 70]
  k: [20, 40, 80]
  snapshot_time_s: 1.0

optimal_k:
  l0_mm: [0.400, 0.500, 0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  mode_f_count: 3             # as in 2D: Mode F below 0.9 mm; the data-driven split is reported beside it

shapes:
  l0_mm: []

flow:
  cases: []
  hard_cases: []
