# The project's own rosdep keys (rosdep's source format) for PyPI-only dependencies that
# rosdep's databases do not carry. On the bike: list this file in
# /etc/ros/rosdep/sources.list.d/ (`yaml file:///path/to/rosdep/bike.yaml`), then `rosdep update`.
python3-dynamicisttoolkit-pip:
  ubuntu:
    noble:
      pip:
        packages: [dynamicisttoolkit]
