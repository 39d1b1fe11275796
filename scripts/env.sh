# shellcheck shell=bash
# Source this file (from any directory):  . /path/to/repo/scripts/env.sh
# It activates the ROS 2 Jazzy environment (native /opt/ros/jazzy, or the project's .venv with the
# PyPI wheels), sources the workspace overlay if it is built, puts `bike` on PATH and sets the
# project's DDS rules (loopback + shared memory only, see config/fastdds_loopback.xml).
# tests/ and scripts use bike_common.rosenv, which applies the same rules from Python.

# The ROS setup files read unset variables: relax `set -u` while sourcing, restore after.
case $- in *u*) _bike_had_u=1; set +u ;; *) _bike_had_u= ;; esac

BIKE_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
export BIKE_ROOT

if [ -f /opt/ros/jazzy/setup.bash ] && [ -z "${BIKE_FORCE_VENV:-}" ]; then
  # Native ROS 2 Jazzy (the bike, or the docker image).
  # shellcheck disable=SC1091
  . /opt/ros/jazzy/setup.bash
  if [ -f "$BIKE_ROOT/.venv/bin/activate" ]; then
    # shellcheck disable=SC1091
    . "$BIKE_ROOT/.venv/bin/activate"
  fi
elif [ -f "$BIKE_ROOT/.venv/bin/activate" ]; then
  # shellcheck disable=SC1091
  . "$BIKE_ROOT/.venv/bin/activate"
  case ":${AMENT_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
  esac
  case ":${CMAKE_PREFIX_PATH:-}:" in
    *":$VIRTUAL_ENV:"*) ;;
    *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;;
  esac
else
  echo "scripts/env.sh: no ROS 2 found; run 'make setup' in $BIKE_ROOT first" >&2
fi

if [ -f "$BIKE_ROOT/ros2_ws/install/local_setup.bash" ]; then
  # shellcheck disable=SC1091
  . "$BIKE_ROOT/ros2_ws/install/local_setup.bash"
fi

case ":$PATH:" in
  *":$BIKE_ROOT/ros2_ws/install/bike_common/lib/bike_common:"*) ;;
  *) export PATH="$BIKE_ROOT/ros2_ws/install/bike_common/lib/bike_common:$PATH" ;;
esac

# ros2cli is not among the PyPI wheels: a small `ros2` (run, topic list|echo|hz, param get|set;
# bike_common.ros2_shim) only where no real one is on PATH.
case ":$PATH:" in
  *":$BIKE_ROOT/scripts/ros2shim:"*) ;;
  *) if ! command -v ros2 >/dev/null 2>&1; then export PATH="$BIKE_ROOT/scripts/ros2shim:$PATH"; fi ;;
esac

# DDS rules: loopback and shared memory only, no multicast.
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export FASTRTPS_DEFAULT_PROFILES_FILE="$BIKE_ROOT/config/fastdds_loopback.xml"
# With the profile in force this variable makes rmw_fastrtps add sockets on other interfaces.
unset ROS_AUTOMATIC_DISCOVERY_RANGE ROS_LOCALHOST_ONLY
# A fixed default so that two shells on this machine talk; tests pick their own.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"

if [ -n "$_bike_had_u" ]; then set -u; fi
unset _bike_had_u
true
