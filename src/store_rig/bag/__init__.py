"""rosbag2-compatible MCAP bags, without rclpy: write, read (also truncated files), inspect.

- :mod:`.schema`: complete ``ros2msg`` definitions from the installed ``.msg`` files.
- :mod:`.qos`: offered QoS profiles in rosbag2 metadata form.
- :mod:`.writer`: :class:`BagWriter` (bag folder = metadata.yaml + one .mcap).
- :mod:`.reader`: :class:`BagReader` (log-time ordered messages, truncation-tolerant).
- :mod:`.info`: :func:`bag_info` / :func:`format_info` (``store-rig info``).
"""
from .reader import BagError, BagMessage, BagReader, ros_message_class
from .writer import BagWriter

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriter", "ros_message_class"]
