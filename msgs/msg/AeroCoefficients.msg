# Identified ONERA coefficients for one force (lift "L" or moment "M"), one estimator.
std_msgs/Header header         # stamp: the sample that closed the cycle; frame_id empty
uint32 cycle                   # index of this cycle report in the run (0-based; a "no gust cycle" timeout
                               # report counts too)
string coefficient             # "L" or "M"
string method                  # e.g. "lsp_seed000" (Eq. 14) or "output_error"
bool valid                     # false: excitation insufficient or data missing; see reason
string reason                  # why the cycle gave no coefficients (empty when valid)
uint32 cycles                  # number of gust cycles averaged
float64 airspeed               # m/s
float64 theta0                 # rad
float64 frequency              # Hz, excitation frequency
string[] names                 # coefficient names, e.g. ["lambda", "delta", "s"]
float64[] values               # coefficient values, dimensionless
float64[] stderr               # standard errors of values
float64[] scatter              # standard deviation of values across cycles
float64 condition_number       # of the least-squares regressor matrix
float64 snr                    # signal-to-noise ratio of the force coefficient, 1
float64[] loop_alpha           # rad, hysteresis loop abscissa (last cycle)
float64[] loop_measured        # 1, C_z measured along loop_alpha
float64[] loop_simulated       # 1, C_z re-simulated with the identified coefficients
