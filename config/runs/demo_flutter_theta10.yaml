# Main-job flutter run: coupled flutter configuration (seed 000 Sec. IV), unsteady aerodynamics,
# theta0 = 10 deg, vanes off, weak tunnel turbulence (0.05 deg rms in alpha_G) exciting the modes.
# Seed 003's procedure: sub-critical airspeed steps (22, 24, 26 m/s, 150 s each: 30 s settling +
# 120 s for the flutter-margin fit), then a constant-rate ramp (0.02 m/s^2) to 29 m/s and a hold,
# through the LCO onset (linear flutter speed of this model at theta0 = 10 deg: about 27.1 m/s).
rig: ../rig_flutter.yaml
run:
  name: demo_flutter_theta10
  duration: 720.0
  mode: sim_time
  seed: 5
  dof_mode: coupled
  aero_model: unsteady
  theta0_deg: 10.0
  airspeed: 22.0
  airspeed_schedule:
    - {t: 150.0, target: 24.0, rate: 0.0}
    - {t: 300.0, target: 26.0, rate: 0.0}
    - {t: 450.0, target: 29.0, rate: 0.02}
  initial_perturbation:
    h: 0.002
gust:
  enabled: false
  turbulence_deg: 0.05
