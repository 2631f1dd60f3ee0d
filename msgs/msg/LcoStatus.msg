# Classification of the aeroelastic response, published once per detected cycle.
uint8 UNKNOWN = 0
uint8 DECAYING = 1
uint8 GROWING = 2
uint8 LIMIT_CYCLE = 3
uint8 QUASI_PERIODIC = 4
uint8 CHAOTIC = 5
uint8 DIVERGED = 6
uint8 FORCED = 7                # periodic and locked to the measured excitation (gust): not self-excited
std_msgs/Header header         # stamp: report time (run time); frame_id empty
int32 cycle                    # index of the detected cycle since the run start; -1: a report without
                               # a cycle (quiet interval, divergence)
uint8 classification           # one of the constants above
string label                   # the classification as text
string channel                 # signal classified, e.g. "rvdt_pitch"
float64 airspeed               # m/s
float64 amplitude_peak         # signal unit, zero-to-peak amplitude
float64 amplitude_rms          # signal unit
float64[] frequencies          # Hz, dominant frequencies, strongest first
float64 growth_rate            # 1/s, exponential rate of the envelope (negative: decaying)
float64 onset_time             # s since run start at which the class was first held, NaN if none
float64[] poincare_x           # Poincare-section points, first coordinate
float64[] poincare_y           # Poincare-section points, second coordinate
float64 flutter_speed_predicted  # m/s, from sub-critical steps; NaN if not available
float64 flutter_speed_stderr     # m/s
