# Tunnel airspeed set-point (reliable topic /store_plant/airspeed_command).
std_msgs/Header header
float64 target                 # m/s, airspeed to reach
float64 rate                   # m/s^2, ramp rate; 0 or less steps at once
