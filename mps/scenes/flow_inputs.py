"""The flow scene's inputs, checked (mps.api.run_flow, the CLI, and the workflow at its
start): kept apart from mps.scenes.flow, which loads the compiled solver, so that the
Snakefile can check every flow case of a config before its first job without it."""

import math

from ..params import DEFAULT_INLET, INLET_DROPLET_DIAMETER_MM, INLETS, ParameterError
from .droplet import droplet_particle_count


def validate_flow(l0_mm, inflow_mm2_s, line_mm, n_ports, clearance_l0, t_end_s,
                  inlet=DEFAULT_INLET, inlet_droplet_diameter_mm=INLET_DROPLET_DIAMETER_MM,
                  inlet_velocity_m_s=None, angle_deg=None):
    for name, v, lo, hi, unit in (("inflow (--inflow)", inflow_mm2_s, 0.0, 1.0e4, " mm2/s"),
                                  ("line_mm (--line-mm)", line_mm, 0.0, 1.0e4, " mm"),
                                  ("t_end (--t-end)", t_end_s, 0.0, 100.0, " s")):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo < v <= hi):
            raise ParameterError(f"{name} = {v!r}{unit} is outside its valid range ({lo:g}, {hi:g}]{unit}")
    if not (isinstance(n_ports, int) and 1 <= n_ports <= 64):
        raise ParameterError(f"n_ports (--ports) = {n_ports!r} is outside its valid range [1, 64]")
    if not (0.5 <= clearance_l0 <= 3.0):
        raise ParameterError(f"clearance_l0 (--clearance) = {clearance_l0!r} l0 is outside its valid "
                             "range [0.5, 3] l0")
    if inlet not in INLETS:
        raise ParameterError(f"inlet = {inlet!r} is not one of {', '.join(INLETS)}")
    if inlet == "film" and angle_deg is not None and not angle_deg > 0.0:
        # the Nusselt film's thickness (nusselt_film) grows without bound as sin(angle) -> 0
        raise ParameterError(f"angle = {angle_deg!r} deg is outside the film inlet's range "
                             "(0, 90] deg: a horizontal wall has no falling film (use another inlet)")
    if inlet_velocity_m_s is not None and not (math.isfinite(inlet_velocity_m_s)
                                               and 0.0 <= inlet_velocity_m_s <= 5.0):
        raise ParameterError(f"inlet velocity = {inlet_velocity_m_s!r} m/s is outside its valid "
                             "range [0, 5] m/s")
    if inlet == "droplet":
        d = inlet_droplet_diameter_mm
        if not (math.isfinite(d) and d > 0 and droplet_particle_count(l0_mm * 1e-3, d * 1e-3) >= 1):
            raise ParameterError(f"inlet droplet diameter = {d!r} mm is outside its valid range: "
                                 f"at l0 = {l0_mm:g} mm it must be at least "
                                 f"{l0_mm * math.sqrt(2.0 / math.pi):.3g} mm (one particle)")
        reach_mm = d + 3.1 * l0_mm
    else:
        reach_mm = 3.1 * l0_mm * n_ports
    if line_mm <= reach_mm:
        raise ParameterError(f"line_mm (--line-mm) = {line_mm!r} mm is outside its valid range: it "
                             f"must lie past the inlet ports ({reach_mm:.3g} mm)")
