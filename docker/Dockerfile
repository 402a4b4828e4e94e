# ESSG for ROS 2 on a full ROS 2 Jazzy install (Ubuntu 24.04, Python 3.12). Build from the repository root:
#   docker build -f docker/Dockerfile -t essg:jazzy .
#   docker run --rm -it --net=host --ipc=host essg:jazzy                       # explore.launch.py (config robot)
#   docker run --rm -it --net=host --ipc=host essg:jazzy ros2 launch essg_bringup explore.launch.py pose_topic:=/odometry/filtered
# docker/README.md says what was and was not verified.
FROM ros:jazzy-ros-base

ARG DEBIAN_FRONTEND=noninteractive
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
# PEP 668: Ubuntu 24.04's system Python refuses pip without this; pip's packages go to /usr/local
ENV PIP_BREAK_SYSTEM_PACKAGES=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ESSG_ROOT=/ws ROS_DISTRO=jazzy
WORKDIR /ws

# 1. The dependencies every package.xml declares, resolved by rosdep (apt). The package.xml files
#    alone come first, so this layer is rebuilt only when a dependency changes. The pip-only rosdep
#    keys are skipped: step 2 installs those packages pinned instead of rosdep's unpinned pip.
COPY src/essg_interfaces/package.xml src/essg_interfaces/package.xml
COPY src/essg_graph/package.xml src/essg_graph/package.xml
COPY src/essg_sim_bridge/package.xml src/essg_sim_bridge/package.xml
COPY src/essg_perception/package.xml src/essg_perception/package.xml
COPY src/essg_policy/package.xml src/essg_policy/package.xml
COPY src/essg_bringup/package.xml src/essg_bringup/package.xml
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-pip python3-colcon-common-extensions libusb-1.0-0 libgomp1 \
 && rosdep update --rosdistro "$ROS_DISTRO" \
 && rosdep install --from-paths src --ignore-src --rosdistro "$ROS_DISTRO" -y \
      --skip-keys "python3-open3d-pip python3-onnxruntime-pip" \
 && rm -rf /var/lib/apt/lists/*

# 2. What rosdep cannot give (no key, or no Ubuntu 24.04 package), from PyPI, pinned to the
#    versions of requirements/base.txt (test/test_package_deps.py checks they agree). numpy stays
#    Ubuntu's: ROS's compiled message modules are built against it, and numpy 2 cannot load them.
COPY docker/requirements-pip.txt docker/requirements-torch.txt docker/
RUN python3 -c 'import numpy; print(f"numpy=={numpy.__version__}")' > /tmp/constraints.txt \
 && grep -E '^setuptools==' docker/requirements-pip.txt >> /tmp/constraints.txt \
 && pip install -c /tmp/constraints.txt --index-url https://download.pytorch.org/whl/cpu \
      --extra-index-url https://pypi.org/simple -r docker/requirements-torch.txt \
 && pip install -c /tmp/constraints.txt -r docker/requirements-pip.txt \
 && pip install --no-deps procthor==0.0.1.dev2 \
 && python3 -c 'import numpy, torch, torchvision, open3d, onnxruntime, rosbags, mcap_ros2, procthor; print("numpy", numpy.__version__, "torch", torch.__version__)'

# 3. The workspace, built as scripts/setup.sh builds it (same layout: ros2_ws/ beside src/;
#    --symlink-install keeps config/*.yaml pointing into src/, where their ../../../ros2_ws/params
#    paths resolve).
COPY . /ws
RUN source /opt/ros/jazzy/setup.bash \
 && cd ros2_ws && colcon build --base-paths ../src $(python3 ../scripts/workspace_skip.py --colcon-args) \
      --build-base build --install-base install --symlink-install \
      --event-handlers console_cohesion+ --cmake-args -DBUILD_TESTING=OFF

# 4. Every command runs with the ROS install and the overlay sourced.
ENTRYPOINT ["/ws/docker/entrypoint.sh"]
CMD ["ros2", "launch", "essg_bringup", "explore.launch.py"]
