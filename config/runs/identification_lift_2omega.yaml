# Lift identification run with a designed excitation (chosen, not the seed's): as
# identification_lift.yaml, but the gust vane adds a 30 % 2-omega component and the record is
# 60 s.  One gust harmonic gives only the gain and phase of C_L/alpha for three coefficients
# (lambda_L, delta_L, s_L); the 2-omega part supplies the third, so with the seed's 8 % the
# coefficients trade off and a 20 s run scatters by ~6 % rms at realistic sensor noise.  With
# this gust every one of 8 seeds is within 3 % (bench/results/ident_accuracy.md).
rig: ../rig_identification.yaml
run:
  name: identification_lift_2omega
  duration: 60.0
  mode: sim_time
  seed: 1
  dof_mode: plunge_only
  aero_model: unsteady
  theta0_deg: 0.0
  airspeed: 25.7
gust:
  frequency: 4.29
  amplitude_deg: 1.0
  harmonic2_ratio: 0.3        # chosen (seed: ~0.08)
  harmonic2_phase_deg: 40.0
  wander_amplitude: 0.03
  wander_phase_deg: 3.0
  turbulence_deg: 0.02
sensors:          # chosen: the accuracy benchmark's "realistic" levels (RVDT 0.5 %, accelerometer 1 % of signal RMS)
  rvdt_plunge: {noise_std: 2.4e-6}
  accel_plunge: {noise_std: 0.0035}
