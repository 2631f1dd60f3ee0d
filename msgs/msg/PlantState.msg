# True state of the store model (the emulated physics), one block of samples.
# h positive opposite to lift, phi positive nose-up (rig-model.md).  Displacements are
# total values: h = h_bar + h_hat, phi = phi_bar + phi_hat (static equilibrium + perturbation).
std_msgs/Header header
uint64 first_sample            # index of the first sample since the run started
float64 sample_period          # s
float64[] h                    # m, plunge displacement
float64[] h_dot                # m/s
float64[] h_ddot               # m/s^2
float64[] phi                  # rad, pitch displacement
float64[] phi_dot              # rad/s
float64[] phi_ddot             # rad/s^2
float64[] alpha                # rad, angle of attack theta0 + phi + h_dot/u + alpha_G
float64[] c_l                  # 1, lift coefficient L / (q S0)
float64[] c_m                  # 1, pitch moment coefficient M_e / (q S0 l)
float64[] c_l1                 # 1, linear lift state C_L1 (seed 000 Eq. 8)
float64[] c_l2                 # 1, stall lift state C_L2 (Eq. 9)
float64[] c_l2_dot             # 1/s, d C_L2 / dt
float64[] c_m1                 # 1, linear moment state C_M1
float64[] c_m2                 # 1, stall moment state C_M2
float64[] c_m2_dot             # 1/s
float64[] airspeed             # m/s, tunnel airspeed u at each sample
float64[] alpha_g              # rad, gust angle alpha_G acting on the model (the plant's input)
float64 theta0                 # rad, initial (set) pitch angle
float64 h_bar                  # m, static equilibrium plunge at the block's final airspeed
float64 phi_bar                # rad, static equilibrium pitch at the block's final airspeed
