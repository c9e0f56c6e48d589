"""Names, units and long names of every quantity chaints reads or writes.

Pure data, shared by the schema, the case file, the dataset and the figures
(units in CF/UDUNITS syntax). The model itself is documented in docs/model.md.
"""

from __future__ import annotations

#: case keys (the model's and the solver's) -> (units, long_name)
PARAMETERS: dict[str, tuple[str, str]] = {
    "length": ("m", "chain length L"),
    "mass": ("kg", "chain mass M"),
    "n_elements": ("1", "number of elements NE"),
    "k_c": ("N m-1", "axial stiffness in tension K_so"),
    "k_contact": ("N m-1", "axial stiffness in contact K_sc"),
    "axial_law": ("", "axial spring law"),
    "gap": ("m", "gap (play) per element d_max"),
    "c1": ("1", "sharpness of the smooth gap indicator c1"),
    "k_d": ("N", "axial dashpot coefficient k_d"),
    "v_ref": ("m s-1", "reference elongation rate"),
    "c_c": ("N m rad-1", "bending stiffness c_c"),
    "c_d": ("N m", "rotational dashpot coefficient c_d"),
    "n": ("1", "dissipation exponent n (0 Coulomb, 1 viscous)"),
    "eps": ("1", "regularisation of the power-law dashpots"),
    "c_air": ("kg m-1", "quadratic air drag coefficient"),
    "g": ("m s-2", "gravitational acceleration"),
    "opening": ("m", "opening d_o between O and P"),
    "reference_elements": ("1", "NE for which the per-element parameters are given"),
    "omega_ref": ("rad s-1", "reference rate of the rotational dashpot"),
    "t_end": ("s", "end time"),
    "stop_after_fall": ("s", "time simulated after t_fall"),
    "fps": ("s-1", "output frame rate"),
    "ts_type": ("", "PETSc TS type"),
    "rtol": ("1", "relative tolerance of the time integrator"),
    "atol": ("m", "absolute tolerance of the time integrator on the positions"),
    "atol_velocity": ("m s-1", "absolute tolerance of the time integrator on the velocities"),
    "max_steps": ("1", "maximum number of time steps"),
    "max_wall": ("s", "maximum wall time of the run"),
}

#: the model's keys (docs/model.md, parameter table), in the kernels' order
MODEL_KEYS = (
    "length",
    "mass",
    "n_elements",
    "k_c",
    "k_contact",
    "axial_law",
    "gap",
    "c1",
    "k_d",
    "v_ref",
    "c_c",
    "c_d",
    "n",
    "eps",
    "c_air",
    "g",
    "opening",
)

#: phase metrics of one run (paper section 4) -> (units, long_name)
METRICS: dict[str, tuple[str, str]] = {
    "t_fall": ("s", "fall time: tip vertical velocity first turns positive"),
    "fall_ratio": ("1", "t_fall / sqrt(2 L / g)"),
    "y_tip_min": ("m", "tip height at t_fall (its lowest point during the fall)"),
    "v_tip_max": ("m s-1", "peak tip speed before t_fall"),
    "t_vmax": ("s", "time of peak tip speed"),
    "a_tip_max": ("m s-2", "peak tip acceleration magnitude"),
    "t_amax": ("s", "time of peak tip acceleration"),
    "tension_max": ("N", "peak force on the support |F_O|"),
    "t_tension_max": ("s", "time of peak |F_O|"),
    "tension_ratio": ("1", "tension_max / (M g)"),
    "fx_max": ("N", "peak horizontal support force |F_Ox|"),
    "t_fx_max": ("s", "time of peak |F_Ox|"),
    "fy_max": ("N", "peak vertical support force |F_Oy|"),
    "t_fy_max": ("s", "time of peak |F_Oy|"),
    "t_whip_start": ("s", "whip start: tip velocity turns to 45 degrees below horizontal"),
    "t_whip_end": ("s", "whip end: tip velocity turns to 45 degrees above horizontal"),
    "whip_duration": ("s", "t_whip_end - t_whip_start"),
    "lead_over_free_fall": ("1", "largest (y_ff - y_tip) / L before t_fall"),
    "t_rebound_apex": ("s", "rebound apex: tip vertical velocity turns negative after t_fall"),
    "rebound_height": ("m", "tip height at the rebound apex above y_tip_min"),
    "t_buckling": ("s", "onset of local buckling: the falling strand's bow grows by 3 mm"),
    "buckling_position": ("m", "arc length from the tip to the largest buckle deviation"),
    "buckling_amplitude": ("m", "largest growth of the falling strand's deviation from its chord"),
    "buckling_wavelength": ("m", "wavelength of the buckle: twice its half-wave"),
    "wave_speed": ("m s-1", "speed of the upward transverse wave front during the whip"),
    "wave_speed_tension": ("m s-1", "sqrt(N / mu), N the tension at the wave front (eq. 24)"),
    "dissipated_fraction": ("1", "dissipated work at t_fall over released potential energy"),
    "energy_error": ("1", "max |E(t) + W_d(t) - E(0)| over released potential energy"),
}

#: solver statistics of one run, and the tolerances it ran with, that the dataset (and a
#: sweep's ledger) carries -> (units, long_name)
SOLVER_STATS: dict[str, tuple[str, str]] = {
    "steps": ("1", "accepted time steps"),
    "rejected_steps": ("1", "rejected time steps"),
    "snes_iterations": ("1", "nonlinear (SNES) iterations"),
    "ksp_iterations": ("1", "linear (KSP) iterations"),
    "function_evals": ("1", "IFunction evaluations"),
    "jacobian_evals": ("1", "IJacobian evaluations"),
    "wall_time": ("s", "wall time of the case"),
    "t_reached": ("s", "time the integration reached"),
    "rtol_effective": ("1", "relative tolerance the TS ran with (-ts_rtol over rtol)"),
    "atol_effective": ("m", "absolute tolerance on the positions the TS ran with"),
    "atol_velocity_effective": ("m s-1", "absolute tolerance on the velocities the TS ran with"),
}
