# Duke external-store model, flutter/LCO configuration (seed 000 Sec. IV):
# same masses and damping, f_h = 1.5 Hz, f_phi = 2.0 Hz, x_m = -0.06.
published:
  structure:
    R0: 0.025
    l: 0.268
    f_h: 1.5
    f_phi: 2.0
    zeta_h: 0.008
    zeta_phi: 0.021
    J_e: 0.00844
    m_m: 0.91
    m_s: 1.083
    x_m: -0.06
  aero:
    a_L: 2.99
    a_M: 0.88
    lambda_L: 0.195
    delta_L: 1.615
    s_L: 2.51
    lambda_M: 0.32
    delta_M: -3.1
    s_M: 1.2
chosen:
  air_density: 1.225
  # Eq. (10) static stall and Eq. (9) coefficients: seed Figs. 3 and 6 are plots only.
  # Chosen (docs/flutter.md, "Chosen stall curves") so that the Sec. V trends come out:
  # unsteady flutter speed falls and quasi-steady rises with theta0 beyond stall, LCO with
  # unsteady aerodynamics only for theta0 > ~8 deg, quasi-steady LCO at theta0 = -5 deg
  # of ~2.4 deg just above flutter.  Identical in rig_identification.yaml.
  stall_lift:
    alpha_s_deg: 8.5
    k_stall: 23.4
    w: [0.003, 0.012]
    d: [0.011, 0.046]
    e: [-2.7, -1.65]
  stall_moment:
    alpha_s_deg: 8.5
    k_stall: 0.25
    w: [0.006, 1.32]
    d: [0.86, 0.19]
    e: [3.3, -4.4]
  probe_gain: 2.0
extra_physics: {}
