# Lift identification run (seed 000 Sec. III.D.1): plunge only, u = 25.7 m/s, theta0 = 0,
# gust 4.29 Hz about 1 deg with a small 2-omega part.
rig: ../rig_identification.yaml
run:
  name: identification_lift
  duration: 20.0
  mode: sim_time
  seed: 1
  dof_mode: plunge_only
  aero_model: unsteady
  theta0_deg: 0.0
  airspeed: 25.7
gust:
  frequency: 4.29
  amplitude_deg: 1.0
  harmonic2_ratio: 0.08
  harmonic2_phase_deg: 40.0
  wander_amplitude: 0.03
  wander_phase_deg: 3.0
  turbulence_deg: 0.02
sensors:          # chosen: the accuracy benchmark's "realistic" levels (RVDT 0.5 %, accelerometer 1 % of signal RMS)
  rvdt_plunge: {noise_std: 2.4e-6}
  accel_plunge: {noise_std: 0.0035}
