"""ROS 2 glue: topic names, QoS profiles, lockstep flow control (rclpy only here)."""
