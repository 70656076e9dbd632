$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  Configuration of the MPS droplet / flow study (config/config.yaml is the
  paper's whole study, config/quick.yaml a small smoke test). Defaults fill in
  what a config leaves out.
type: object
$defs:
  positive: {type: number, exclusiveMinimum: 0, maximum: 1.0e+9}      # finite (.inf refused)
  l0: {type: number, minimum: 0.001, maximum: 6.0}   # run files name l0 to 3 decimals (mm)
  angle: {type: number, exclusiveMinimum: 0, maximum: 90}
  flow_case:
    type: object
    properties:
      case: {type: integer, minimum: 1}
      l0_mm: {$ref: "#/$defs/l0"}
      k: {type: number, exclusiveMinimum: 0}
      inflow_mm2_s: {type: number, exclusiveMinimum: 0}
    required: [case, l0_mm, k, inflow_mm2_s]
    additionalProperties: false
properties:
  results_dir: {type: string, minLength: 1, default: results}
  dim: {enum: [2, 3], default: 2,
        description: "2: the paper's study; 3: the same droplet study in 3D (config/config3d.yaml, docs/design.md §5.3)"}
  compare_2d_dir: {type: ["string", "null"], default: null,
                   description: "dim 3 only: the results_dir of a finished 2D study, for the 2D-beside-3D table (dims_compare)"}
  t_end_s: {$ref: "#/$defs/positive", default: 2.0}
  dt_s: {$ref: "#/$defs/positive", default: 5.0e-5}
  sample_dt_s: {$ref: "#/$defs/positive", default: 0.005}
  terminal_window_s: {$ref: "#/$defs/positive", default: 0.5}
  numerics: {type: object, default: {}, description: "extra mps Numerics keywords for every run"}
  large_flow_threads: {type: integer, minimum: 1, default: 1,
                       description: "threads of a flow job that will hold 3000 particles or more (the reference flows from 167 mm^2/s, the regime map's high inflows; mps.study.flow_threads). 1 on a 2-core machine, where two one-thread jobs do more; 2 on a cluster, where it shortens the study (README 'Threads')"}
  target_velocity_m_s: {$ref: "#/$defs/positive", default: 0.47}
  reference:
    type: object
    default: {}
    properties:
      l0_mm: {$ref: "#/$defs/l0", default: 0.2}
      angle_deg: {$ref: "#/$defs/angle", default: 50.0}
      k: {type: ["number", "null"], exclusiveMinimum: 0, default: null}
    additionalProperties: false
  angle_k:
    type: object
    properties:
      l0_mm: {$ref: "#/$defs/l0", default: 0.2}
      angles_deg: {type: array, items: {$ref: "#/$defs/angle"}, minItems: 1, uniqueItems: true}
      k: {type: array, items: {type: number, exclusiveMinimum: 0}, minItems: 1, uniqueItems: true}
      snapshot_time_s: {type: ["number", "null"], minimum: 0, default: 1.0}
    required: [angles_deg, k]
    additionalProperties: false
  optimal_k:
    type: object
    properties:
      angle_deg: {$ref: "#/$defs/angle", default: 50.0}
      l0_mm: {type: array, items: {$ref: "#/$defs/l0"}, minItems: 1, uniqueItems: true}
      mode_f_count: {type: integer, minimum: 0, default: 4}
      mode_f_k: {$ref: "#/$defs/positive", default: 14.0}
      bracket_points: {type: integer, minimum: 2, default: 5}
      bracket_ratio: {type: number, exclusiveMinimum: 1, default: 1.4142136}
      max_expansions: {type: integer, minimum: 0, default: 6}
      rel_tol: {$ref: "#/$defs/positive", default: 0.01}
      max_refine: {type: integer, minimum: 1, default: 4}
      nonmonotonic_tol: {type: number, minimum: 0, default: 0.02}
      contact_mode_c: {type: number, minimum: 0, maximum: 1, default: 0.5}
      perturb_l0: {type: number, minimum: 0, maximum: 0.3, default: 0.02}
      perturb_seeds: {type: integer, minimum: 1, maximum: 1000, default: 5}
      k_min: {$ref: "#/$defs/positive", default: 0.01}
      k_max: {$ref: "#/$defs/positive", default: 100000.0}
    required: [l0_mm]
    additionalProperties: false
  shapes:
    type: object
    default: {}
    properties:
      l0_mm: {type: array, items: {$ref: "#/$defs/l0"}, uniqueItems: true, default: []}
      time_s: {$ref: "#/$defs/positive", default: 1.0}
    additionalProperties: false
  flow:
    type: object
    default: {}
    properties:
      seeds: {type: integer, minimum: 1, maximum: 1000, default: 10}
      hard_seeds: {type: integer, minimum: 0, maximum: 1000, default: 10}
      first_seed: {type: integer, minimum: 0, default: 0}
      t_end_s: {$ref: "#/$defs/positive", default: 2.0}
      line_mm: {$ref: "#/$defs/positive", default: 500.0}
      angle_deg: {$ref: "#/$defs/angle", default: 50.0}
      use_optimal_k: {type: boolean, default: false}
      fig7_inflow_mm2_s: {$ref: "#/$defs/positive", default: 83.3}
      numerics: {type: object, default: {}, description: "extra Numerics keywords (over the study-wide numerics) for every flow run: Table 3's and the flow_reference, size_k flows compared with them (mps.study.flow_numerics)"}
      cases: {type: array, items: {$ref: "#/$defs/flow_case"}, default: []}
      hard_cases: {type: array, items: {$ref: "#/$defs/flow_case"}, default: []}
    additionalProperties: false
  flow_reference:
    type: object
    default: {}
    description: the water flow against a fine-resolution reference (snakemake reference_flow)
    properties:
      l0_mm: {$ref: "#/$defs/l0", default: 0.2}
      k: {type: ["number", "null"], exclusiveMinimum: 0, default: null}
      inflow_mm2_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
      seeds: {type: integer, minimum: 1, maximum: 1000, default: 1}
      inlet: {enum: [column, rest, film, droplet], default: column}
      t_end_s: {$ref: "#/$defs/positive", default: 2.0}
      line_mm: {$ref: "#/$defs/positive", default: 500.0}
      angle_deg: {$ref: "#/$defs/angle", default: 50.0}
      regime:
        type: object
        default: {}
        properties:
          inflow_mm2_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
          seeds: {type: integer, minimum: 1, maximum: 1000, default: 2}
          reference_inflow_mm2_s: {type: array, items: {$ref: "#/$defs/positive"}, default: [],
                                   description: "the reference above its own inflows, as far as its cost allows"}
          reference_seeds: {type: integer, minimum: 1, maximum: 1000, default: 3}
          cases:
            type: array
            default: []
            items:
              type: object
              properties:
                l0_mm: {$ref: "#/$defs/l0"}
                k: {type: number, exclusiveMinimum: 0}
              required: [l0_mm, k]
              additionalProperties: false
        additionalProperties: false
      inlets:
        type: object
        default: {}
        properties:
          families: {type: array, items: {enum: [column, rest, film, droplet]}, default: []}
          inflow_mm2_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
          seeds: {type: integer, minimum: 1, maximum: 1000, default: 1}
          cases:
            type: array
            default: []
            items:
              type: object
              properties:
                l0_mm: {$ref: "#/$defs/l0"}
                k: {type: ["number", "null"], exclusiveMinimum: 0}
              required: [l0_mm, k]
              additionalProperties: false
        additionalProperties: false
      ejections:
        type: object
        default: {}
        description: "what the ejected particles are, traced step by step (snakemake flow_ejections)"
        properties:
          inflow_mm2_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
          seeds: {type: integer, minimum: 1, maximum: 1000, default: 3}
          cases:
            type: array
            default: []
            items:
              type: object
              properties:
                l0_mm: {$ref: "#/$defs/l0"}
                k: {type: number, exclusiveMinimum: 0}
              required: [l0_mm, k]
              additionalProperties: false
        additionalProperties: false
    additionalProperties: false
  flow_animation:
    type: object
    default: {}
    description: "pictures of the flow (snakemake flow_animation): runs with frames kept, one GIF each"
    properties:
      cases:
        type: array
        default: []
        items:
          type: object
          properties:
            l0_mm: {$ref: "#/$defs/l0"}
            k: {type: ["number", "null"], exclusiveMinimum: 0,
                description: "null: the flow reference's k (flow_reference.k, else the optimal k at l0_mm)"}
          required: [l0_mm, k]
          additionalProperties: false
      inflow_mm2_s: {$ref: "#/$defs/positive", default: 83.3}
      seed: {type: integer, minimum: 0, default: 0}
      inlet: {enum: [column, rest, film, droplet], default: column}
      t_end_s: {$ref: "#/$defs/positive", default: 2.0}
      line_mm: {$ref: "#/$defs/positive", default: 500.0}
      angle_deg: {$ref: "#/$defs/angle", default: 50.0}
      frame_dt_s: {$ref: "#/$defs/positive", default: 0.02, description: "frames kept every frame_dt_s"}
      windows_mm:
        type: array
        default: [[0, 30], [475, 505]]
        description: "x ranges (mm) drawn at true aspect below the whole slope"
        items: {type: array, items: {type: number}, minItems: 2, maxItems: 2}
      vmax_m_s: {$ref: "#/$defs/positive", default: 0.8, description: "top of the velocity colour scale"}
      fps: {$ref: "#/$defs/positive", default: 10}
      dpi: {$ref: "#/$defs/positive", default: 80}
    additionalProperties: false
  size_k:
    type: object
    default: {}
    description: the size-aware k (snakemake size_k; docs/design.md "A size-aware k")
    properties:
      l0_mm: {type: array, items: {$ref: "#/$defs/l0"}, default: [],
              description: "the map's spacings (the reference l0 among them)"}
      diameters_mm: {type: array, items: {$ref: "#/$defs/positive"}, default: [],
                     description: "calibrated droplet diameters"}
      held_out_diameters_mm: {type: array, items: {$ref: "#/$defs/positive"}, default: [],
                              description: "sizes the map does not calibrate, checked at every l0"}
      curve_diameters_mm: {type: array, items: {$ref: "#/$defs/positive"}, default: [],
                           description: "sizes with u_ref(D) at the reference only: the u_ref curve the size model interpolates along"}
      reference_seeds: {type: integer, minimum: 1, maximum: 1000, default: 3,
                        description: "starts per size at the reference: seed 0 exact, others perturbed"}
      held_out_reference_seeds: {type: [integer, "null"], minimum: 1, maximum: 1000, default: null,
                                 description: "starts per held-out size at the reference (null: reference_seeds); their scatter is the held-out check's tolerance"}
      check_seeds: {type: integer, minimum: 1, maximum: 1000, default: 1,
                    description: "starts per held-out droplet (and k model, l0): seed 0 exact, others perturbed"}
      perturb_l0: {type: number, minimum: 0, maximum: 0.3, default: 0.02}
      flow_inflow_mm2_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
      flow_seeds: {type: integer, minimum: 1, maximum: 1000, default: 1}
      flow_cases:
        type: array
        default: []
        items:
          type: object
          properties:
            l0_mm: {$ref: "#/$defs/l0"}
          required: [l0_mm]
          additionalProperties: false
    additionalProperties: false
  speed_error:
    type: object
    default: {}
    description: the speed-vs-error target (snakemake speed_error)
    properties:
      finest_l0_mm: {$ref: "#/$defs/l0", default: 0.15, description: "finer than the paper's 0.2 mm"}
      finest_dt_s: {$ref: "#/$defs/positive", default: 4.0e-5, description: "within its capillary limit"}
      theory_l0_mm: {type: array, items: {$ref: "#/$defs/l0"}, default: []}
      dt_l0_mm: {type: array, items: {$ref: "#/$defs/l0"}, default: [],
                 description: "l0 of the time-step study; its droplets run at the optimal k of each, so an l0 outside optimal_k.l0_mm gets a search of its own (not in Table 2's table or fits)"}
      dt_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
    additionalProperties: false
  dt_convergence:
    type: object
    default: {}
    description: "the terminal velocity against dt from several starts, the Poisson relaxation per step and scaled below reference_dt_s (snakemake dt_convergence; README 'Time step'); a dt past an l0's stability limits is left out"
    properties:
      cases:
        type: array
        default: []
        items:
          type: object
          properties:
            l0_mm: {$ref: "#/$defs/l0"}
            k: {type: number, minimum: 0}
          required: [l0_mm, k]
          additionalProperties: false
      dt_s: {type: array, items: {$ref: "#/$defs/positive"}, default: []}
      starts: {type: integer, minimum: 1, default: 4}
      perturb_l0: {type: number, minimum: 0, maximum: 0.3, default: 0.02}
      reference_dt_s: {$ref: "#/$defs/positive", default: 5.0e-5}
    additionalProperties: false
required: [angle_k, optimal_k]
additionalProperties: false
