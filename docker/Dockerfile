# The bike's image: native ROS 2 Jazzy (apt) plus the project's Python dependencies in a venv
# that sees the system site-packages (rclpy comes from /opt/ros/jazzy). Build from the repo root:
#   docker build -f docker/Dockerfile -t bike-stack .
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-o", "pipefail", "-c"]
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-venv python3-pip python3-dev can-utils \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/bike
COPY requirements/ requirements/
RUN python3 -m venv --system-site-packages .venv \
 && .venv/bin/pip install --no-cache-dir -c requirements/constraints.txt -r requirements/python.txt

COPY config/ config/
COPY scripts/ scripts/
COPY ros2_ws/colcon_defaults.yaml ros2_ws/colcon_defaults.yaml
COPY src/ src/
COPY hardware/ hardware/

# Every package of the workspace (tests/test_docker.py checks this list against src/ and hardware/).
ARG BIKE_PACKAGES="bike_msgs bike_common bike_model bike_balance bike_mpc bike_estimation bike_supervisor bike_sim bike_bag bike_can_bridge bike_bringup"
RUN source /opt/ros/jazzy/setup.bash \
 && cd ros2_ws \
 && COLCON_DEFAULTS_FILE=/opt/bike/ros2_ws/colcon_defaults.yaml colcon build --packages-select ${BIKE_PACKAGES}

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
