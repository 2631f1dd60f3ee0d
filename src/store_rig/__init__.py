"""Emulator of a wind-tunnel aeroelastic store rig as a suite of ROS 2 nodes."""
import os as _os
import sys as _sys

# Progress bars (tqdm) repaint several times a second; in a log file or CI output (stderr not a
# terminal) that is a line per repaint, so there they update every 30 s unless the user set
# TQDM_MININTERVAL.  tqdm reads TQDM_* variables when it is first imported.
if not getattr(_sys.stderr, "isatty", lambda: False)():
    _os.environ.setdefault("TQDM_MININTERVAL", "30")
