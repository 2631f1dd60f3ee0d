# Duke external-store model, identification configuration.
# published: values printed in seed 000 (Sec. II parameters, Sec. III.D identified
#            coefficients at u = 25.7 m/s, theta0 = 0).
# chosen:    values the seed does not give; ours, documented in docs/model.md.
published:
  structure:          # seed 000 Sec. II
    R0: 0.025         # m
    l: 0.268          # m
    f_h: 4.34         # Hz
    f_phi: 6.13       # Hz
    zeta_h: 0.008
    zeta_phi: 0.021
    J_e: 0.00844      # kg m^2
    m_m: 0.91         # kg, model
    m_s: 1.083        # kg, supports
    K_h: 1480.96      # N/m (checked against m w_h^2)
    K_phi: 12.543     # N m/rad (checked against J_e w_phi^2)
  aero:               # seed 000 Sec. III.D
    a_L: 2.99         # 1/rad, a0
    a_M: 0.88         # 1/rad, b_m
    lambda_L: 0.195
    delta_L: 1.615
    s_L: 2.51
    lambda_M: 0.32
    delta_M: -3.1
    s_M: 1.2
chosen:
  air_density: 1.225  # kg/m^3, standard sea level (seed gives none)
  x_m: 0.0            # X_m/l: not given for the identification model (DOF locked, no effect)
  stall_lift:         # Eq. (10) and Eq. (9) curves; seed Figs. 3 and 6 are plots only
    alpha_s_deg: 8.0
    k_stall: 4.0
    w: [0.04, 0.5]
    d: [0.30, 0.5]
    e: [0.0, -0.6]
  stall_moment:
    alpha_s_deg: 8.0
    k_stall: 1.2
    w: [0.03, 0.5]
    d: [0.25, 0.5]
    e: [0.0, -0.6]
  probe_gain: 2.0     # 1/rad: Delta p = probe_gain q alpha_G (two-tube probe calibration)
extra_physics: {}     # none: the nominal model of rig-model.md
