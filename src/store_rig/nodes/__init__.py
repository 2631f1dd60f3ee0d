"""Thin rclpy nodes over the ROS-free core (one module per executable)."""
