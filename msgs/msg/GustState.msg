# Lateral gust produced by the vane-driven gust generator, one block of samples.
# Block i of a stream covers samples [k0, k0 + n) with k0 = i * n; sample j is at
# header.stamp + j * sample_period.  Blocks rather than single samples keep the
# message rate (800 Hz / block length) within what rclpy subscribers sustain.
std_msgs/Header header
uint64 first_sample            # index k0 of the first sample since the run started
float64 sample_period          # s (1/800 by default)
float64[] alpha_g              # rad, gust angle alpha_G = v_lateral / u (seed 000 Eq. 5)
float64[] alpha_g_dot          # rad/s, time derivative of alpha_G
float64[] v_lateral            # m/s, lateral gust velocity u_y
float64 frequency_cmd          # Hz, commanded vane frequency at the end of the block
float64 amplitude_cmd          # rad, commanded gust-angle amplitude at the end of the block
