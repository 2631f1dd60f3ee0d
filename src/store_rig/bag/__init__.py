"""rosbag2 bags without rclpy: write, read (any rosbag2 layout, also truncated or damaged), inspect.

- :mod:`.schema`: complete ``ros2msg`` definitions from the installed ``.msg`` files.
- :mod:`.qos`: offered QoS profiles in rosbag2 metadata form (every version's, normalised).
- :mod:`.writer`: :class:`BagWriter` (bag folder = metadata.yaml + one .mcap).
- :mod:`.layout`: which files make a bag, what its metadata.yaml says (versions 1-9).
- :mod:`.reader`: :class:`BagReader` (log-time ordered messages over every file of a bag);
  :mod:`.mcap_file`: one MCAP file (truncation-tolerant, damaged chunks named or skipped);
  :mod:`.db3`: sqlite3 files.
- :mod:`.recover`: :func:`recover` (``store-rig info --recover``).
- :mod:`.info`: :func:`bag_info` / :func:`format_info` (``store-rig info``).
"""
from .mcap_file import BagMessage
from .reader import BagError, BagReader, ros_message_class
from .writer import BagWriter

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriter", "ros_message_class"]
