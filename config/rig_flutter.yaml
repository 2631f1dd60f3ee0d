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
  stall_lift:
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
  probe_gain: 2.0
extra_physics: {}
