# Conditions of the tunnel run, published (transient-local) at start and on every change.
uint8 PLUNGE_ONLY = 0
uint8 PITCH_ONLY = 1
uint8 COUPLED = 2
std_msgs/Header header
float64 airspeed               # m/s, tunnel airspeed u at the stamped sample; during a ramp u then moves
                               # at airspeed_rate towards airspeed_target (store_rig.airspeed.ramp_airspeed)
float64 airspeed_target        # m/s, target of a running ramp (equal to airspeed when steady)
float64 airspeed_rate          # m/s^2, ramp rate (0 when steady)
float64 theta0                 # rad, initial pitch angle
float64 air_density            # kg/m^3, rho
uint8 dof_mode                 # PLUNGE_ONLY, PITCH_ONLY or COUPLED
string aero_model              # "unsteady" (ONERA Eqs. 7-10) or "quasi_steady"
string configuration           # name of the run configuration
string run_id                   # the run this message belongs to (store-rig launch: unique per run; empty in older bags)
