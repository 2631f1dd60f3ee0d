# Moment identification run (seed 000 Sec. III.D.2): pitch only, u = 25.7 m/s, gust 6.2 Hz.
rig: ../rig_identification.yaml
run:
  name: identification_moment
  duration: 20.0
  mode: sim_time
  seed: 2
  dof_mode: pitch_only
  aero_model: unsteady
  theta0_deg: 0.0
  airspeed: 25.7
gust:
  frequency: 6.2
  amplitude_deg: 1.0
  harmonic2_ratio: 0.08
  harmonic2_phase_deg: 40.0
  wander_amplitude: 0.03
  wander_phase_deg: 3.0
  turbulence_deg: 0.02
sensors:          # chosen: the accuracy benchmark's "realistic" levels (RVDT 0.5 %, accelerometer 1 % of signal RMS)
  rvdt_pitch: {noise_std: 3.1e-5}
  accel_pitch: {noise_std: 0.095}
