#!/usr/bin/env bash
# Entry point of the ESSG image: ROS 2 Jazzy + the workspace overlay, then the given command.
set -e
# shellcheck disable=SC1091
source /opt/ros/jazzy/setup.bash
# shellcheck disable=SC1091
source /ws/ros2_ws/install/setup.bash
export ESSG_ROOT=/ws
# `essg ...` (record, bag, launch, graph, caption) without a venv: the installed entry point
export PATH="/ws/ros2_ws/install/essg_bringup/lib/essg_bringup:$PATH"
# the large-message Fast DDS profile of env.sh (16 MB shared-memory segments + UDP); override or set empty
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE+x}" ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE=/ws/src/essg_bringup/config/fastdds_large_data.xml
fi
exec "$@"
