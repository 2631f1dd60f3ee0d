"""The rig and its inputs, without ROS: configuration, physical parameters, the structural and
aerodynamic model (seed 000 Eqs. 1-10), gust, tunnel airspeed, sensors, noise, and the
emulated rig block by block."""
