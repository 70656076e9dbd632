# The paper's whole study (Kushiya, Koshizuka, Koyama & Nakajima; docs/design.md §3).
# Run: snakemake --workflow-profile workflow/profiles/default   (2 cores; name the
# profile: Snakemake looks for a default one only in profiles/ beside the Snakefile),
# or on a cluster: snakemake --workflow-profile workflow/profiles/slurm
# Schema (and every default): workflow/schemas/config.schema.yaml

results_dir: results          # runs/, tables/, figures/, logs/, benchmarks/ go below it

# every droplet run
t_end_s: 2.0                  # paper: 2 s of sliding
dt_s: 5.0e-5
sample_dt_s: 0.005
terminal_window_s: 0.5        # terminal velocity = mean vx over the last 0.5 s
numerics: {}                  # extra mps Numerics keywords for every run (e.g. relaxation: 0.2)
# Threads of a flow job that will hold 3000 particles or more (the reference flows from
# 167 mm^2/s, the regime map's high inflows). 1 here: on 2 cores two one-thread jobs do
# more than one job on two; 2 on a cluster, where it shortens the study (README "Threads").
large_flow_threads: 1

# The optimal k of every l0 matches this terminal velocity: the paper's reference
# droplet (l0 = 0.2 mm, alpha = 50 deg) slides at 0.47 m/s (paper 3.2).
target_velocity_m_s: 0.47

reference:
  l0_mm: 0.200
  angle_deg: 50.0
  k: null                     # null: the optimal k found at l0_mm (the k giving 0.47 m/s)

# Paper 3.2: terminal velocity and contact angles against slope angle and k at l0 = 0.2 mm
angle_k:
  l0_mm: 0.200
  angles_deg: [30, 40, 50, 60, 70]
  k: [10, 15, 20, 30]
  snapshot_time_s: 1.0        # shape (contact angles) at t = 1 s

# Paper 3.3, Table 2: the optimal k for each l0
optimal_k:
  angle_deg: 50.0
  l0_mm: [0.200, 0.300, 0.500, 0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  mode_f_count: 4             # the paper's split: the 4 smallest l0 are Mode F
  mode_f_k: 14.0              # first guess where eq. 18's k is smaller
  bracket_points: 5
  bracket_ratio: 1.4142136
  max_expansions: 6
  rel_tol: 0.01
  max_refine: 4
  nonmonotonic_tol: 0.02
  contact_mode_c: 0.5
  perturb_l0: 0.02
  perturb_seeds: 5

# Fig. 4: droplet shapes at t = 1.0 s, at the optimal k
shapes:
  l0_mm: [0.200, 0.500, 1.000, 2.127]
  time_s: 1.0

# Paper 4, Table 3: water flow, 10 seeds per case
flow:
  seeds: 10
  hard_seeds: 10
  t_end_s: 2.0
  line_mm: 500.0
  angle_deg: 50.0
  use_optimal_k: false        # false: Table 3's k; true: our k_opt of the same l0
  fig7_inflow_mm2_s: 83.3
  cases:
    - {case: 1, l0_mm: 0.500, k: 19, inflow_mm2_s: 83.3}
    - {case: 2, l0_mm: 1.000, k: 15, inflow_mm2_s: 83.3}
    - {case: 3, l0_mm: 1.000, k: 15, inflow_mm2_s: 167}
    - {case: 4, l0_mm: 1.000, k: 15, inflow_mm2_s: 250}
    - {case: 5, l0_mm: 1.000, k: 15, inflow_mm2_s: 333}
    - {case: 6, l0_mm: 4.254, k: 250, inflow_mm2_s: 83.3}
    - {case: 7, l0_mm: 4.254, k: 250, inflow_mm2_s: 167}
    - {case: 8, l0_mm: 4.254, k: 250, inflow_mm2_s: 250}
    - {case: 9, l0_mm: 4.254, k: 250, inflow_mm2_s: 333}
  # not in Table 3: the paper left these out (particles ejected at the inlet)
  hard_cases:
    - {case: 10, l0_mm: 0.500, k: 19, inflow_mm2_s: 167}
    - {case: 11, l0_mm: 0.500, k: 19, inflow_mm2_s: 250}
    - {case: 12, l0_mm: 0.500, k: 19, inflow_mm2_s: 333}

# Speed against error (snakemake ... speed_error): every optimal_k l0 with its k,
# the eq. 18 k at the Mode C l0, a spacing finer than the paper's with the
# reference k (dt within its capillary limit, 4.3e-5 s at 0.15 mm), and dt.
speed_error:
  finest_l0_mm: 0.150
  finest_dt_s: 4.0e-5
  theory_l0_mm: [0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  dt_l0_mm: [0.500, 1.000]
  dt_s: [2.5e-5, 5.0e-5, 1.0e-4, 2.0e-4]

# Beyond the paper: the terminal velocity against the time step, 4 starts each, with the
# Poisson relaxation per step (the paper's scheme) and scaled below reference_dt_s
# (snakemake dt_convergence; not in the default target: about 10 min on 2 cores; README
# "Time step"). Each l0 with its optimal k (results/tables/optimal_k.nc); a dt past an
# l0's stability limits is left out (0.2 mm: 1e-4 s).
dt_convergence:
  cases:
    - {l0_mm: 0.200, k: 14.208}
    - {l0_mm: 0.500, k: 17.611}
    - {l0_mm: 1.000, k: 14.737}
  dt_s: [1.0e-4, 5.0e-5, 2.5e-5, 1.0e-5]
  starts: 4
  perturb_l0: 0.02
  reference_dt_s: 5.0e-5

# Beyond the paper: the water flow against a fine-resolution reference
# (snakemake reference_flow, flow_regime, flow_inlets, or flow_reference_all;
# not in the default target: about 2 h on 2 cores of a quiet host for this budget, README
# "The water flow against a reference"). The coarse cases are the `flow`
# cases above at the reference's inflows.
flow_reference:
  l0_mm: 0.200                # the droplet study's reference resolution
  k: null                     # null: the optimal k at l0_mm from <results_dir>/tables/optimal_k.nc
  inflow_mm2_s: [83.3, 167, 250, 333]
  seeds: 10                   # per inflow; a 2 s run at 333 mm^2/s takes about 7 min on one core of a quiet host
  inlet: column
  t_end_s: 2.0
  line_mm: 500.0
  angle_deg: 50.0
  regime:                     # mean and spread against inflow per resolution
    inflow_mm2_s: [83.3, 167, 250, 333, 500, 700, 1000]
    seeds: 3                  # where a flow case above has the same l0, k, Q its runs are used
    # the reference above its own inflows, as far as its cost allows (a 2 s run at
    # 500 mm^2/s held up to 16,450 particles alive, at 700 up to 18,815)
    reference_inflow_mm2_s: [500, 700]
    reference_seeds: 3
    cases:
      - {l0_mm: 0.500, k: 19}
      - {l0_mm: 1.000, k: 15}
      - {l0_mm: 4.254, k: 250}
  inlets:                     # the inlet families (mps flow --inlet) at two resolutions
    families: [column, rest, film, droplet]
    inflow_mm2_s: [83.3]
    seeds: 3                  # the column's are the reference's seeds 0-2
    cases:
      - {l0_mm: 0.200, k: null}   # null: the reference k
      - {l0_mm: 1.000, k: 15}
  ejections:                  # what the ejected particles are (snakemake flow_ejections, mps.ejections):
    inflow_mm2_s: [700, 1000] # the inflows at which the coarse flows eject
    seeds: 3                  # the regime map's seeds; the same runs, traced step by step
    cases:
      - {l0_mm: 0.500, k: 19}
      - {l0_mm: 1.000, k: 15}

# Pictures of the flow (snakemake flow_animation; not in the default target: the
# reference run takes about 10 min on one core): one run per case with the
# particles' positions and velocities kept every frame_dt_s, one GIF each
# (results/figures/flow_animation_l0_<l0>mm.gif): the whole slope, and the
# windows_mm at true aspect.
flow_animation:
  cases:
    - {l0_mm: 0.200, k: null}   # null: the flow reference's k
    - {l0_mm: 1.000, k: 15}
  inflow_mm2_s: 83.3
  seed: 0
  inlet: column
  t_end_s: 2.0
  line_mm: 500.0
  angle_deg: 50.0
  frame_dt_s: 0.02
  windows_mm: [[0, 30], [475, 505]]
  vmax_m_s: 0.8
  fps: 10
  dpi: 80

# Beyond the paper: a droplet-size-aware k (snakemake size_k; not in the default
# target, README "A size-aware k"). u_ref(D) at the reference (reference.l0_mm and
# its k), the map k_opt(l0, D) over these l0 and D (searched as optimal_k does, with
# u_ref(D) as the target), held-out sizes at every l0, and the flow with the size-aware
# k at flow_reference's inflows against the reference flow.
size_k:
  l0_mm: [0.200, 0.300, 0.500, 0.800, 0.900, 1.000, 1.345, 2.127, 3.008, 4.254]
  diameters_mm: [0.6, 1.2, 2.4, 3.0, 4.0, 4.8, 5.7, 8.0, 9.6]
  held_out_diameters_mm: [3.4, 6.8]
  # u_ref(D) only (no search): the curve between the calibrated sizes that the size model
  # interpolates along (docs/design.md "A size-aware k"); none of them a held-out size
  curve_diameters_mm: [0.85, 1.7]
  reference_seeds: 3          # seed 0 the exact layout, 1-2 perturbed by perturb_l0 l0
  # u_ref of the held-out sizes from ten starts: its scatter is the held-out check's tolerance,
  # and three starts misjudge it (6.8 mm: 0.0032 m/s from three, 0.0068 from ten; README)
  held_out_reference_seeds: 10
  check_seeds: 3              # starts of each held-out droplet, the same way (mean and scatter)
  perturb_l0: 0.02
  flow_inflow_mm2_s: [83.3, 167, 250, 333]
  flow_seeds: 3                # seeds of each size-aware flow case (the reference has 10)
  flow_cases:
    - {l0_mm: 0.500}
    - {l0_mm: 1.000}
    - {l0_mm: 4.254}
