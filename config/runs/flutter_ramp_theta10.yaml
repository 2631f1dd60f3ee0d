# Coupled flutter-configuration airspeed ramp at theta0 = 10 deg (seed 000 Sec. V, unsteady
# aerodynamics; seed 003's constant-rate dynamic-pressure ramp).  Vanes off; a weak tunnel
# turbulence (0.05 deg rms in alpha_G) and a 2 mm plunge perturbation seed the flutter mode.
#
# Where the LCO onset lies in this model (offline, store_rig.model.pipeline + store_rig.monitor.lco, seed 1,
# rig_flutter.yaml's chosen stall curves as committed): the linearised flutter speed at
# theta0 = 10 deg is about 27.1-27.3 m/s (store-rig flutter; the seed gives 25.4 m/s with its
# own stall curves); with this ramp the detector first reports "growing" at t = 403 s,
# u = 28.9 m/s, and a limit cycle from t = 470 s at the 29 m/s hold (95 % of the later
# reports), 15.4 deg pitch amplitude at 1.69 Hz.  That LCO is larger than the +-10 deg
# amplitude stops of seed 003, so the stops are not fitted here (the model's own LCO is
# shown; with the detector's default stop check the record is "diverged" from t = 465 s);
# the campaign (store_rig.monitor.campaign, seed 003's procedure) fits them and backs the airspeed
# off when the detector reports growth, an LCO or the stops.
rig: ../rig_flutter.yaml
run:
  name: flutter_ramp_theta10
  duration: 900.0
  mode: sim_time
  seed: 1
  dof_mode: coupled
  aero_model: unsteady
  theta0_deg: 10.0
  airspeed: 22.0
  airspeed_schedule:
    - {t: 60.0, target: 29.0, rate: 0.02}     # 22 -> 29 m/s at 0.02 m/s^2 (t = 60 .. 410 s), then held
  initial_perturbation:
    h: 0.002
gust:
  enabled: false
  turbulence_deg: 0.05
