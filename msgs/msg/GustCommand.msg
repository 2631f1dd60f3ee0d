# Set-point change for the gust generator (reliable topic /gust_generator/command).
std_msgs/Header header
bool enabled                   # vanes running
float64 frequency              # Hz, vane (gust) frequency; NaN leaves it unchanged
float64 amplitude              # rad, gust-angle amplitude; NaN leaves it unchanged
