# Frequency-response identification of C(k) (seed 001 method): a stepped-frequency gust sweep
# on the plunge-only (lift) configuration of seed 000 Sec. III.D.1, u = 25.7 m/s, theta0 = 0.
# Each step holds one vane frequency for 8 s (the start of a step is trimmed by 30-50 % and
# its last 10 % dropped before the FFT ratio; a step needs >= 12 whole gust cycles).
# Reduced frequency k = pi f l / u = 0.0328 f (1/Hz): 2 Hz -> 0.066, 8 Hz -> 0.26.
# Analyse the recording with:  store-rig analyze <bag> --bode ck.png
rig: ../rig_identification.yaml
run:
  name: sweep_ck
  duration: 80.0
  mode: sim_time
  seed: 3
  dof_mode: plunge_only
  aero_model: unsteady
  theta0_deg: 0.0
  airspeed: 25.7
gust:
  frequency: 2.0
  amplitude_deg: 1.0
  harmonic2_ratio: 0.08
  harmonic2_phase_deg: 40.0
  wander_amplitude: 0.03
  wander_phase_deg: 3.0
  turbulence_deg: 0.02
  sweep:
    - {frequency: 2.0, duration: 8.0}
    - {frequency: 3.0, duration: 8.0}
    - {frequency: 3.5, duration: 8.0}
    - {frequency: 4.0, duration: 8.0}
    - {frequency: 4.29, duration: 8.0}
    - {frequency: 4.6, duration: 8.0}
    - {frequency: 5.0, duration: 8.0}
    - {frequency: 6.0, duration: 8.0}
    - {frequency: 7.0, duration: 8.0}
    - {frequency: 8.0, duration: 8.0}
