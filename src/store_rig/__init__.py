"""Emulator of a wind-tunnel aeroelastic store rig as a suite of ROS 2 nodes."""
