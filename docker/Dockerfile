# The bike's image: native ROS 2 Jazzy (apt) plus the project's run-time Python dependencies in
# a venv that sees the system site-packages (rclpy comes from /opt/ros/jazzy); no test tools. Build from the repo root:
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
COPY bringup/ bringup/

# Every package of the workspace (tests/test_docker.py checks this list against src/, hardware/ and bringup/).
ARG BIKE_PACKAGES="bike_msgs bike_common bike_model bike_balance bike_mpc bike_estimation bike_supervisor bike_sim bike_bag bike_viz bike_can_bridge bike_bringup"
# colcon under the venv's interpreter: every entry point's shebang is /opt/bike/.venv/bin/python,
# which sees /opt/ros/jazzy and the venv (scripts/venv_colcon.py).
RUN source /opt/ros/jazzy/setup.bash \
 && cd ros2_ws \
 && COLCON_DEFAULTS_FILE=/opt/bike/ros2_ws/colcon_defaults.yaml \
    /opt/bike/.venv/bin/python /opt/bike/scripts/venv_colcon.py build --packages-select ${BIKE_PACKAGES}

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
