# The project's own rosdep source: keys the ros/rosdistro databases do not have.
# Install on the bike: an entry in /etc/ros/rosdep/sources.list.d/, e.g.
#   echo "yaml file://$PWD/rosdep/bike.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-bike.list
#   rosdep update
# Versions are pinned in requirements/python.txt (what `make setup` installs).
python3-dask-pip:
  ubuntu:
    noble:
      pip:
        packages: [dask]
python3-distributed-pip:
  ubuntu:
    noble:
      pip:
        packages: [distributed]
python3-pyarrow-pip:
  ubuntu:
    noble:
      pip:
        packages: [pyarrow]
