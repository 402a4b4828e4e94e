# Source me (bash): the venv, the ROS 2 wheels' prefix and the colcon overlay of ros2_ws/.
#   source env.sh
# After this, `essg ...`, the node executables under ros2_ws/install/<pkg>/lib/<pkg>/ and
# `import essg_*` work from any directory.
ESSG_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
export ESSG_ROOT
if [ ! -x "$ESSG_ROOT/.venv/bin/python" ]; then
  echo "env.sh: no virtual environment at $ESSG_ROOT/.venv; run scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
VIRTUAL_ENV_DISABLE_PROMPT=1 source "$ESSG_ROOT/.venv/bin/activate"
# The ros-jazzy-* wheels install share/, lib/ and include/ at the venv root: ament's
# resource index (message packages, rmw implementations) must find them there.
case ":${AMENT_PREFIX_PATH:-}:" in
  *":$VIRTUAL_ENV:"*) ;;
  *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
if [ -z "${ESSG_NO_OVERLAY:-}" ] && [ -f "$ESSG_ROOT/ros2_ws/install/local_setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$ESSG_ROOT/ros2_ws/install/local_setup.bash"
fi
case ":$PATH:" in
  *":$ESSG_ROOT/bin:"*) ;;
  *) export PATH="$ESSG_ROOT/bin:$PATH" ;;
esac
# Large-message Fast DDS profile (16 MB shared-memory segments): RGB-D frames exceed the
# default 0.5 MB segment and would fall back to fragmented UDP (bench/bench_recorder.py).
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ -f "$ESSG_ROOT/src/essg_bringup/config/fastdds_large_data.xml" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$ESSG_ROOT/src/essg_bringup/config/fastdds_large_data.xml"
fi
