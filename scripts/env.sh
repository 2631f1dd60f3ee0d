# shellcheck shell=bash
# Environment of the project: `source scripts/env.sh` (bash or zsh), after scripts/bootstrap.sh.
#
# - Activates .venv (Python 3.11 + ROS 2 Jazzy wheels; the venv is the ROS prefix).
# - Sources ros_ws/install/local_setup.*: AMENT_PREFIX_PATH, PYTHONPATH (store_rig from the
#   source tree via the symlink install, store_rig_msgs generated code) and LD_LIBRARY_PATH
#   (ros_ws/install/store_rig_msgs/lib: the typesupport libraries that rmw loads by name).
#   The wheels' own libraries are added by ros-wheels-bootstrapper, which re-executes every
#   .venv python once with LD_LIBRARY_PATH = its entries + the entries already set here, so
#   both sets are found. They are deliberately not put on the shell's LD_LIBRARY_PATH, where
#   they would shadow system libraries for every other program.
# - Puts ros_ws/install/store_rig/lib/store_rig on PATH: the node executables of setup.py
#   (the same files `ros2 run store_rig <exe>` would run). They start with
#   #!<repo>/.venv/bin/python and import store_rig from the source tree, so edits need no
#   rebuild; only a new entry point or launch file does (make build). `store-rig` itself is
#   in ros_ws/install/store_rig/bin, which local_setup puts on PATH.
# - DDS discovery stays on this host unless ROS_AUTOMATIC_DISCOVERY_RANGE is already set.
#   For a rig spread over several hosts: export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET
#   (and the same ROS_DOMAIN_ID everywhere) before sourcing this file.
# - rcl log files go to <repo>/log/ros unless ROS_LOG_DIR is set.
#
# A child process (subprocess) inherits all of this; run it with this venv's python
# ("$VIRTUAL_ENV/bin/python", sys.executable in a .venv python) and do not drop
# LD_LIBRARY_PATH, PYTHONPATH or AMENT_PREFIX_PATH from its environment.

if [ -n "${ZSH_VERSION:-}" ]; then
  # shellcheck disable=SC2296
  _sr_here="${(%):-%x}"
else
  _sr_here="${BASH_SOURCE[0]:-$0}"
fi
_sr_root="$(cd "$(dirname "$_sr_here")/.." && pwd -P)"

if [ ! -x "$_sr_root/.venv/bin/python" ] || [ ! -f "$_sr_root/ros_ws/install/local_setup.bash" ]; then
  echo "scripts/env.sh: $_sr_root is not set up yet; run: make build   (or scripts/bootstrap.sh)" >&2
  unset _sr_here _sr_root
  return 1 2>/dev/null || exit 1
fi

_sr_prepend() {  # _sr_prepend VAR DIR: put DIR first in VAR, once, without empty entries
  local _var="$1" _dir="$2" _rest _item _new=""
  eval "_rest=\"\${$_var:-}\""
  while [ -n "$_rest" ]; do
    _item="${_rest%%:*}"
    case "$_rest" in *:*) _rest="${_rest#*:}" ;; *) _rest="" ;; esac
    if [ -n "$_item" ] && [ "$_item" != "$_dir" ]; then _new="${_new:+$_new:}$_item"; fi
  done
  eval "export $_var=\"\$_dir\${_new:+:\$_new}\""
}

# Activate the venv (what bin/activate does, minus the prompt change).
unset PYTHONHOME
export VIRTUAL_ENV="$_sr_root/.venv"
_sr_prepend PATH "$VIRTUAL_ENV/bin"
# The venv is the only underlay: a ROS install sourced earlier (/opt/ros/...) would mix
# distributions, so the prefix paths are reset, then local_setup puts the overlay in front.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$VIRTUAL_ENV"

# colcon's scripts are not written for `set -u`; relax it while they run.
case $- in *u*) _sr_u=1; set +u ;; *) _sr_u= ;; esac
if [ -n "${ZSH_VERSION:-}" ]; then
  COLCON_CURRENT_PREFIX="$_sr_root/ros_ws/install" . "$_sr_root/ros_ws/install/local_setup.zsh"
else
  COLCON_CURRENT_PREFIX="$_sr_root/ros_ws/install" . "$_sr_root/ros_ws/install/local_setup.bash"
fi
unset COLCON_CURRENT_PREFIX
if [ -n "$_sr_u" ]; then set -u; fi

_sr_prepend LD_LIBRARY_PATH "$_sr_root/ros_ws/install/store_rig_msgs/lib"
_sr_prepend PATH "$_sr_root/ros_ws/install/store_rig/lib/store_rig"

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_sr_root/log/ros}"
# Small dense problems (the flutter-margin ERA fits, the 10x10 eigenproblems) run far slower
# with a multithreaded BLAS on a shared 2-core machine; one thread unless the user says otherwise.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
mkdir -p "$ROS_LOG_DIR" 2>/dev/null || true
export STORE_RIG_ROOT="$_sr_root"

unset -f _sr_prepend
unset _sr_here _sr_root _sr_u
