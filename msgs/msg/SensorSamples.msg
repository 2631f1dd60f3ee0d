# One block of samples from one emulated transducer, in calibrated engineering units.
# The calibration imperfections (gain error, offset, noise, quantization, analog filter)
# are part of the values, as in a real DAQ record.
std_msgs/Header header
uint64 first_sample            # index of the first sample since the run started
float64 sample_period          # s
string channel                 # e.g. "rvdt_pitch", "rvdt_plunge", "accel_plunge", "accel_pitch", "gust_probe"
string unit                    # SI unit of samples: "m", "rad", "m/s^2", "rad/s^2", "Pa"
float64[] samples              # the block of samples, in `unit`
float64 noise_std              # standard deviation of the additive noise, in `unit` (0 if none)
float64 quantization_step      # LSB size in `unit` (0 if not quantized)
