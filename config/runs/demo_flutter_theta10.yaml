# Main-job flutter run: coupled flutter configuration (seed 000 Sec. IV), unsteady aerodynamics,
# theta0 = 10 deg, vanes off, weak tunnel turbulence (0.05 deg rms in alpha_G) exciting the modes.
# Seed 003's procedure: sub-critical airspeed steps (22, 23.5, 25, 26.5 m/s, 150 s each: 30 s
# settling + 120 s for the flutter-margin fit), then a constant-rate ramp (0.02 m/s^2) to 29 m/s and
# a hold, through the LCO onset (linear flutter speed of this model at theta0 = 10 deg: about
# 27.1 m/s).  Chosen: four steps up to 0.98 u_f.  With the earlier three (22, 24, 26 m/s) the
# Zimmerman-Weissenburger prediction over seeds 1-6 ranged 26.6-47.7 m/s with standard errors up
# to 11 m/s; with these four it ranged 26.8-28.2 m/s, standard errors 0.05-1.3 m/s.
rig: ../rig_flutter.yaml
run:
  name: demo_flutter_theta10
  duration: 870.0
  mode: sim_time
  seed: 5
  dof_mode: coupled
  aero_model: unsteady
  theta0_deg: 10.0
  airspeed: 22.0
  airspeed_schedule:
    - {t: 150.0, target: 23.5, rate: 0.0}
    - {t: 300.0, target: 25.0, rate: 0.0}
    - {t: 450.0, target: 26.5, rate: 0.0}
    - {t: 600.0, target: 29.0, rate: 0.02}   # 26.5 -> 29 m/s by t = 725 s, then held
  initial_perturbation:
    h: 0.002
gust:
  enabled: false
  turbulence_deg: 0.05
